"""The shared inputs of a job, made once per env and budget: the expert (trained if missing), the demonstrations
(collected if missing, or the user's file), the baseline and diagnostic episodes, and where each is cached."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from bench.core import demos as demos_mod
from bench.core.config import Budget
from bench.core.demos import Demonstrations
from bench.core.envs import EnvSpec, get_spec
from bench.core.errors import BenchError
from bench.core.policies import Policy, RandomPolicy
from bench.core.protocols import protocol_of
from bench.core.seeding import (
    EPISODES_PER_SEED,
    HELD_OUT_SEED_BASE,
    LADDER_SEED_BASE,
    episode_seeds,
)
from bench.stages.diagnostics import (
    LADDER,
    NoisyPolicy,
    ladder_policy,
)
from bench.stages.experts import ExpertKey, ensure_expert, expert_key, load_expert


@dataclass(frozen=True)
class Job:
    method: str
    env_id: str
    seed: int


@dataclass(frozen=True)
class Inputs:
    """What the shared stages produced for one env under one budget."""

    spec: EnvSpec
    budget: Budget
    expert: Policy
    expert_name: str
    demos: Demonstrations
    demos_source: str
    demos_digest: str | None = None
    """SHA-256 of a user-supplied demonstrations file's bytes (None for the harness's own, which are named by how
    they were collected): in the run key, so a file overwritten with other data is another run, not a finished one."""
    demos_n: int | None = None
    """How many of the file's episodes `demos` holds where the budget's `demos_n` left some out; None: all."""


def prepare(env_id: str, budget: Budget, results: Path, demos_file: Path | None = None) -> Inputs:
    """Expert (trained if missing) and demonstrations (collected if missing, or the user's file, validated)."""
    budget = budget.for_env(env_id)
    spec = env_spec(env_id, budget)
    user_demos = demos_mod.load(demos_file, spec) if demos_file is not None else None  # fail before training
    key = expert_key(spec, budget)
    expert = ensure_expert(key, results, episodes_to_evaluate(spec, budget))  # trains under the expert's lock
    digest = None
    if user_demos is not None:
        demos, source, digest = user_demos, str(demos_file), demos_mod.file_digest(demos_file)
    else:
        path = _demonstrations_path(results, env_id, budget, key)
        demos = demos_mod.ensure(
            path, spec, lambda: demos_mod.collect_expert(expert, spec, budget.demo_episodes, key.seed)
        )
        source = str(path.relative_to(results))
    demos, kept = _first_episodes(demos, budget.demos_n, source)
    return Inputs(spec, budget, expert, key.name, demos, source, digest, kept)


def _first_episodes(demos: Demonstrations, n: int | None, source: str) -> tuple[Demonstrations, int | None]:
    """The first `n` episodes of `demos` and `n`, or all of them and None (`n` None or every episode)."""
    if n is None or n == demos.n_episodes:
        return demos, None
    if n > demos.n_episodes:
        raise BenchError(f"--demos-n {n}: {source} holds {demos.n_episodes} episodes")
    return demos.head(n), n


def env_spec(env_id: str, budget: Budget) -> EnvSpec:
    """The env as a run of `budget` (already `for_env`) uses it: under the budget's protocol, and with RL meeting the
    absorbing state as the budget chose (`Budget.absorbing_in_rl`)."""
    return get_spec(env_id).under(budget.protocol).with_absorbing_in_rl(budget.absorbing_in_rl)


def _collected_as(source: str, budget: Budget, env_id: str) -> str:
    """A demonstration file's source name: under a protocol that names its runs the episodes come from that
    protocol's env (full horizon), so they are other files, and so are those of an env whose `fixed` semantics
    were revised (`EnvSpec.revised_fixed_env`); `paper` keeps the names the committed files have."""
    protocol = protocol_of(budget.protocol)
    revised = get_spec(env_id).under(budget.protocol).revised_fixed_env if protocol.names_runs else None
    return protocol.collected_as(source, revised.file_tag if revised is not None else None)


def _demonstrations_path(results: Path, env_id: str, budget: Budget, key: ExpertKey) -> Path:
    return demos_mod.demo_path(results, env_id, _collected_as(f"expert-{key.name}", budget, env_id), budget.demo_episodes,
                               key.seed)


def _baseline_path(results: Path, env_id: str, budget: Budget) -> Path:
    return demos_mod.demo_path(results, env_id, _collected_as("random", budget, env_id), budget.baseline_episodes,
                               budget.expert_seed)


def baseline_path(inputs: Inputs, results: Path) -> Path:
    return _baseline_path(results, inputs.spec.env_id, inputs.budget)


def baseline(inputs: Inputs, results: Path) -> Demonstrations:
    """Uniform-random-policy trajectories, shared by every method and seed."""
    spec, n, seed = inputs.spec, inputs.budget.baseline_episodes, inputs.budget.expert_seed
    return demos_mod.ensure(baseline_path(inputs, results), spec, lambda: demos_mod.collect_baseline(spec, n, seed))


def _diagnostic_episodes(budget: Budget) -> int:
    return max(2, min(budget.demo_episodes, 10))


def _diagnostic_path(results: Path, env_id: str, budget: Budget, expert_name: str, source: str) -> Path:
    return demos_mod.demo_path(results, env_id, _collected_as(f"{source}-{expert_name}", budget, env_id),
                               _diagnostic_episodes(budget), budget.expert_seed)


def _diagnostic_demos(inputs: Inputs, results: Path, source: str, policy: Policy, seed_base: int) -> Demonstrations:
    """A few episodes (cached) with seeds of their own range, which no method saw: for the reward diagnostics."""
    spec, budget = inputs.spec, inputs.budget
    path = _diagnostic_path(results, spec.env_id, budget, inputs.expert_name, source)
    n = _diagnostic_episodes(budget)
    seeds = episode_seeds(seed_base, budget.expert_seed, n)
    return demos_mod.ensure(path, spec, lambda: demos_mod.collect(policy, spec, n, seeds))


@dataclass(frozen=True)
class DataFiles:
    """Where an env's shared data under a budget (and its protocol) is cached, whether or not it exists yet."""

    demonstrations: Path
    """The expert episodes every method learns from."""
    held_out_expert: Path
    """Expert episodes no method saw: the reward diagnostics' expert states."""
    random_policy: Path
    """Uniform-random-policy episodes: the diagnostics' random states and LogReg-IRL's baseline."""


def data_files(env_id: str, budget: Budget, results: Path) -> DataFiles:
    budget = budget.for_env(env_id)
    key = expert_key(get_spec(env_id), budget)
    return DataFiles(_demonstrations_path(results, env_id, budget, key),
                     _diagnostic_path(results, env_id, budget, key.name, "heldout"),
                     _baseline_path(results, env_id, budget))


def diagnostic_files(env_id: str, budget: Budget, results: Path) -> tuple[Path, Path]:
    """The held-out expert and the random-policy states' files: what `bench status --diagnose` scores a running
    fit's networks on (it never collects)."""
    files = data_files(env_id, budget, results)
    return files.held_out_expert, files.random_policy


def held_out_expert(inputs: Inputs, results: Path) -> Demonstrations:
    """Expert episodes no method saw."""
    return _diagnostic_demos(inputs, results, "heldout", inputs.expert, HELD_OUT_SEED_BASE)


def noisy_expert(inputs: Inputs, results: Path) -> Demonstrations:
    """The expert taking a random action 30% of the time: states between expert and random, true rewards."""
    seed = inputs.budget.expert_seed
    policy = NoisyPolicy(inputs.expert, RandomPolicy(inputs.spec.spaces[1], seed), 0.3, seed)
    return _diagnostic_demos(inputs, results, "noisy", policy, HELD_OUT_SEED_BASE + EPISODES_PER_SEED // 2)


def policy_ladder(inputs: Inputs, results: Path) -> list[Demonstrations]:
    """The policy ladder (`diagnostics.LADDER`): per rung a few cached episodes, seeds of their own range."""
    seed, space = inputs.budget.expert_seed, inputs.spec.spaces[1]
    rungs = []
    for k, noise in enumerate(LADDER):
        policy = ladder_policy(inputs.expert, RandomPolicy(space, LADDER_SEED_BASE + seed + k), space, noise,
                               LADDER_SEED_BASE + seed + k)
        rungs.append(_diagnostic_demos(inputs, results, f"ladder{noise:g}", policy,
                                       LADDER_SEED_BASE + k * (EPISODES_PER_SEED // len(LADDER))))
    return rungs


def episodes_to_evaluate(spec: EnvSpec, budget: Budget) -> int:
    return budget.eval_episodes or spec.eval_episodes


def peek(env_id: str, budget: Budget, results: Path) -> Inputs | None:
    """The shared inputs of an env where they already exist (expert trained, demonstrations collected), else
    None: what `--dry-run` needs to name each job's run directory, without training or collecting anything."""
    budget = budget.for_env(env_id)
    spec = env_spec(env_id, budget)
    key = expert_key(spec, budget)
    path = _demonstrations_path(results, env_id, budget, key)
    if not (key.dir(results) / "model.zip").exists() or not path.exists():
        return None
    source = str(path.relative_to(results))
    demos, kept = _first_episodes(demos_mod.load(path, spec, user_supplied=False), budget.demos_n, source)
    return Inputs(spec, budget, load_expert(key, results), key.name, demos, source, demos_n=kept)
