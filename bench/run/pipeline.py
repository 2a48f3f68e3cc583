"""One job of the grid, stage by stage: expert → demos → method.fit → (RL on a learned reward) → evaluate → store.

Experts and demonstrations are shared by every method and seed (they depend on the env and budget only) and are
made under a lock, so that two runners never train the same expert at once. Expert and Random are rows of every
grid, evaluated under the same protocol. A job holds its run directory's lock while it runs; a finished run
(its record.json exists, written last) is returned as it is; a partial one is redone from the start. What is done
later with the reward a finished run learned (RL for another length, relearning, backfilled diagnostics) is
`bench.run.saved_rewards`.
"""

from __future__ import annotations

import logging
import shutil
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

import numpy as np

from bench.core import demos as demos_mod
from bench.core.config import Budget, build_config, config_dict, run_key_config
from bench.core.demos import Demonstrations
from bench.core.envs import EnvSpec, get_spec
from bench.core.errors import BenchError
from bench.core.policies import Policy, RandomPolicy
from bench.core.seeding import (
    EPISODES_PER_SEED,
    HELD_OUT_SEED_BASE,
    LADDER_SEED_BASE,
    episode_seeds,
    seed_everything,
)
from bench.core.store import (
    KEPT_REWARD_FILE,
    RECORD,
    REWARD_FILE,
    as_written,
    attempt,
    config_hash,
    locked,
    read_json,
    run_dir,
    utc_now,
    versions,
    write_json,
    write_npz,
)
from bench.core.true_rewards import observed_true_reward
from bench.run.record import (
    Attempt,
    Cost,
    DemoSummary,
    Diagnostics,
    EvalCost,
    Evaluation,
    RLCost,
    RLSteps,
    RunRecord,
    StageCost,
    Sweep,
)
from bench.stages.diagnostics import (
    LADDER,
    NoisyPolicy,
    epic_diagnostics,
    ladder_diagnostics,
    ladder_policy,
    reward_diagnostics,
    reward_map,
)
from bench.stages.evaluate import EvalResult, evaluate
from bench.stages.experts import ExpertKey, ensure_expert, expert_key, load_expert
from bench.stages.reward_env import AsTrained
from bench.stages.rl import train_on_reward
from methods import get_method
from methods.base import Learned, RunLog, SavableReward, Task, report_info
from methods.nets import pick_device

log = logging.getLogger(__name__)

REFERENCE_ROWS = ("expert", "random")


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
    """A demonstration file's source name: under a protocol other than `paper` the episodes come from that
    protocol's env (full horizon), so they are other files, and so are those of an env whose `fixed` semantics
    were revised (`EnvSpec.revised_fixed_env`); `paper` keeps the names the committed files have."""
    if budget.protocol == "paper":
        return source
    revised = get_spec(env_id).under(budget.protocol).revised_fixed_env
    return f"{source}-{budget.protocol}" + (f"-{revised.file_tag}" if revised is not None else "")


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


ATTEMPTS = "attempts.json"
"""In a run's work/: every attempt at the run (commit, dirty tree, start time), kept across kills."""


def _start_attempt(out: Path, protocol: str) -> list[dict]:
    """Log this attempt beside the run's checkpoints and return every attempt so far, this one last. A
    paper-budget run from a tree with uncommitted changes is allowed but loudly marked (here and in REPORT.md).
    Each attempt names the run's protocol too: the run's path does not, and `bench status --diagnose` needs it."""
    path = out / "work" / ATTEMPTS
    attempts = [*(read_json(path) if path.exists() else []), {**attempt(), "protocol": protocol}]
    write_json(path, attempts)
    if attempts[-1]["git_dirty"]:
        log.warning("%s: the code has uncommitted changes; the record will say so (git_dirty)", out)
    if len(attempts) > 1:  # a killed run continues from its checkpoints: say so, and since when
        log.warning("%s: resuming (attempt %d; the first started %s)", out, len(attempts), attempts[0]["started_at"])
    return attempts


def _any_dirty(flags: list[bool | None]) -> bool | None:
    """True if any attempt ran uncommitted code; unknown (None) if none did but one ran outside a git checkout."""
    return True if any(flags) else None if None in flags else False


def _record(job: Job, inputs: Inputs, cfg: dict, attempts: list[dict], **parts) -> RunRecord:
    """A run's record: who ran it and on what, with the `parts` its stages produced (evaluation, cost, ...)."""
    return RunRecord(
        method=job.method,
        env=job.env_id,
        seed=job.seed,
        budget=inputs.budget.name,
        protocol=inputs.budget.protocol,
        config=cfg,
        expert=inputs.expert_name,
        demos=DemoSummary(source=inputs.demos_source, **demos_mod.summary(inputs.demos)),
        command=sys.argv,
        versions=versions(),
        git_commit=attempts[-1]["git_commit"],  # the attempt that finished the run
        git_dirty=_any_dirty([a["git_dirty"] for a in attempts]),
        attempts=[Attempt(**a) for a in attempts],
        finished_at=utc_now(),
        **parts,
    )


def _finished(out: Path) -> RunRecord | None:
    """The run's record, None if it has none; a record that does not read (truncated, edited) is one line, and
    stays where it is: it may be the only copy of a finished run, so it is never overwritten by a rerun."""
    if not (out / RECORD).exists():
        return None
    try:
        return RunRecord.load(out)
    except ValueError as e:
        reason = str(e).strip().splitlines()[0]
        raise BenchError(f"{out / RECORD} is not a readable run record ({reason}); restore it from git, or move it "
                         "away to run the job again") from None


def once(out: Path, work: Callable[[], RunRecord]) -> RunRecord:
    """A run's record: the finished one, or what `work` writes, under the run's lock (another runner on the same
    results dir waits there, then finds the record)."""
    if (done := _finished(out)) is not None:
        log.info("skip %s: finished", out)
        # A kill between writing the record and removing the checkpoints leaves them: a finished run never resumes.
        shutil.rmtree(out / "work", ignore_errors=True)
        return done
    with locked(out / ".lock"):
        if (done := _finished(out)) is not None:
            return done
        return work()


def run_reference(row: str, job_env: str, seed: int, inputs: Inputs, results: Path) -> RunRecord:
    """The Expert and Random rows of every table, evaluated like any method."""
    cfg, out = reference_dir(row, job_env, seed, inputs, results)
    return once(out, lambda: _reference(row, job_env, seed, inputs, cfg, out))


def reference_dir(row: str, env_id: str, seed: int, inputs: Inputs, results: Path) -> tuple[dict, Path]:
    """An Expert or Random row's key data and run directory."""
    cfg = {"eval_episodes": episodes_to_evaluate(inputs.spec, inputs.budget),
           "expert": inputs.expert_name if row == "expert" else None, **_protocol_key(inputs.budget, inputs.spec)}
    return cfg, run_dir(results, row, env_id, inputs.budget.name, seed, config_hash(cfg))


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


def job_out_dir(job: Job, inputs: Inputs, results: Path, stages: Stages = "all") -> Path:
    """Where a job's record is, or will be: a reference row's or a method's run directory."""
    if job.method in REFERENCE_ROWS:
        return reference_dir(job.method, job.env_id, job.seed, inputs, results)[1]
    return job_dir(job, inputs, results, stages=stages)[2]


def run_status(out: Path) -> str:
    """A job's run directory (`job_out_dir`): "finished", "partial" (a killed attempt left checkpoints: a rerun
    continues them) or "to run"."""
    if (out / RECORD).exists():
        return "finished"
    return "partial" if (out / "work").exists() else "to run"


def _reference(row: str, job_env: str, seed: int, inputs: Inputs, cfg: dict, out: Path) -> RunRecord:
    spec, n_eval = inputs.spec, cfg["eval_episodes"]
    policy = inputs.expert if row == "expert" else RandomPolicy(spec.spaces[1], seed)
    t0 = time.monotonic()
    attempts = [attempt()]
    result = evaluate(policy, spec, n_eval, seed)
    record = _record(Job(row, job_env, seed), inputs, cfg, attempts, eval=Evaluation.of(result),
                     cost=Cost(eval=EvalCost(wall_s=time.monotonic() - t0)), dir=out)
    record.write(out)
    return record


def method_config(name: str, budget: Budget, extra: dict | None = None):
    """The method's config under a budget: paper defaults, then the budget's table for the method it derives
    from (`config_from`, for variants), then its own table, then `extra` (a sweep point)."""
    overrides = {**budget_method_overrides(name, budget), **(extra or {})}
    return build_config(get_method(name).config_cls, overrides, where=f"method '{name}'")


def budget_method_overrides(name: str, budget: Budget) -> dict:
    """The fields a budget sets for a method: its table for the method the method derives from (`config_from`, for
    variants), then the method's own table, which wins."""
    method = get_method(name)
    return {**budget.method_overrides(getattr(method, "config_from", name)), **budget.method_overrides(name)}


def _protocol_key(budget: Budget, spec: EnvSpec) -> dict:
    """The protocol enters a run key only when it is not `paper`, so that the records made before the protocol
    became an axis keep their keys (the rule `option_added_later` gives method configs); an env whose `fixed`
    semantics were revised adds them (`fixed_env`), so that nothing made at the earlier ones is skipped as finished."""
    if budget.protocol == "paper":
        return {}
    return {"protocol": budget.protocol, **_fixed_env_key(spec.under(budget.protocol))}


def _fixed_env_key(spec: EnvSpec) -> dict:
    revised = spec.revised_fixed_env
    return {} if revised is None else {"fixed_env": revised.tag}


def rl_key(method, inputs: Inputs) -> dict:
    """The RL settings, part of the key of a method whose reward RL trains on. A method that returns a policy runs
    no RL, so its key leaves them out and a change of RL settings reruns nothing of it (its `paper`-protocol records
    were keyed with them until quick's RL changed; they moved to the keys this rule gives)."""
    if method.returns == "policy":
        return {}
    return _rl_settings(inputs.spec, inputs.budget)


def _rl_settings(spec: EnvSpec, budget: Budget) -> dict:
    # 0 stands for "the env spec's value" in keys: the records made when budgets said so with 0 keep their keys;
    # a named RL setup enters the key only where a budget names one (the records before `rl_algo` keep theirs).
    # `absorbing_in_rl` only where a budget sets it away from the env's own: every other key stays as it was.
    return {"rl_timesteps": budget.rl_timesteps or 0,
            "rl_hyperparams": dict(budget.rl_for(spec).hyperparams),
            **({"rl_algo": budget.rl_algo} if budget.rl_algo else {}),
            **({"absorbing_in_rl": spec.rl_absorbing_override}
               if spec.is_fixed_horizon and spec.rl_absorbing_override else {})}


SHARED_SETTINGS = ("expert", "rl_algo", "rl_timesteps", "rl_hyperparams", "fixed_env", "absorbing_in_rl")
"""Run-key fields every method of one env under one budget and protocol shares: the expert (hence the
demonstrations), the RL on learned rewards, and the env's `fixed` semantics where they were revised (`fixed_env`).
Scores made with different values are not comparable."""


def shared_settings(budget: Budget, env_id: str) -> dict:
    """What `SHARED_SETTINGS` a run of `env_id` under `budget` (its protocol included) is keyed with today, as its
    record's config holds them. A finished record with other values was made before the budget changed."""
    budget = budget.for_env(env_id)
    spec = env_spec(env_id, budget)
    return as_written({"expert": expert_key(spec, budget).name, **_rl_settings(spec, budget), **_fixed_env_key(spec)})


StageHook = Callable[[str, int | None, int], None]
"""(stage name, total steps or None, steps done): how a job reports its progress to an inline progress bar."""


def no_stage(name: str, total: int | None, done: int) -> None:
    return None


def learns_reward(name: str) -> bool:
    """Whether a method returns a reward it learned (not a policy, not a control's given reward), as it declares
    (`ReportInfo`)."""
    return report_info(type(get_method(name))).learns_reward


Stages = Literal["all", "reward"]
"""Which stages a job runs: "all" (the grid), or "reward" — reward learning and the reward diagnostics without
RL or evaluation (ablations of a learned reward; such records stay out of Table 1)."""


def run_job(
    job: Job, inputs: Inputs, results: Path, sweep: dict | None = None, on_stage: StageHook = no_stage,
    stages: Stages = "all",
) -> RunRecord:
    """One method on one env with one seed; returns its record (the existing one if already finished).

    `sweep` ({"param": field, "value": v}) sets one method-config field and marks the run as a sweep point.
    """
    method = get_method(job.method)
    if stages == "reward" and not learns_reward(job.method):
        raise BenchError(f"--stages reward diagnoses a learned reward; '{job.method}' learns none")
    cfg, key_data, out = job_dir(job, inputs, results, sweep, stages)
    config = {**key_data, "method": config_dict(cfg)}  # the key's data with the full method config
    return once(out, lambda: run_stages(job, inputs, results, method, config, out, sweep, on_stage, stages,
                                        learn=lambda: learn_stage(job, inputs, results, method, cfg, out, on_stage)))


def job_dir(job: Job, inputs: Inputs, results: Path, sweep: dict | None = None, stages: Stages = "all"):
    """A method job's config, run key data and run directory (where its record is, or will be)."""
    method = get_method(job.method)
    budget = inputs.budget
    cfg = method_config(job.method, budget, {sweep["param"]: sweep["value"]} if sweep is not None else None)
    key_data = {
        "method": run_key_config(cfg),
        "eval_episodes": episodes_to_evaluate(inputs.spec, budget),
        "expert": inputs.expert_name,
        "demos": inputs.demos_source,
        **({"demos_sha256": inputs.demos_digest} if inputs.demos_digest else {}),  # user files only: old keys stay
        "demo_transitions": len(inputs.demos),
        **({"demos_n": inputs.demos_n} if inputs.demos_n is not None else {}),  # N = all keeps today's keys
        "baseline_episodes": budget.baseline_episodes if "baseline" in method.needs else None,
        **(rl_key(method, inputs) if stages == "all" else {}),  # a reward-only run runs no RL
        **({"sweep": sweep} if sweep is not None else {}),
        **_protocol_key(budget, inputs.spec),
        **({"stages": stages} if stages != "all" else {}),  # "all" was the only kind before: old keys stay
    }
    return cfg, key_data, run_dir(results, job.method, job.env_id, budget.name, job.seed, config_hash(key_data))


@dataclass(frozen=True)
class Diagnosis:
    """What the reward-diagnosis stage found: the learned reward as RL trains on it (None for a policy and for the
    env's own reward, which need no diagnosis), its diagnostics, and the baseline they scored it against."""

    reward: AsTrained | None = None
    values: dict = field(default_factory=dict)
    baseline_source: str | None = None
    reward_map: dict | None = None
    """What reward_map.npz holds (the map over the data's range, its start state included), and the states
    (held-out expert and baseline) whose range it covers."""
    map_states: np.ndarray | None = None


@dataclass(frozen=True)
class Trained:
    """What the RL stage produced: the policy evaluated next, its cost and its true-return curve (a method that
    returns a policy runs no RL: zero cost, no curve)."""

    policy: Policy
    cost: RLCost
    curve: list | None = None


def learn_stage(job: Job, inputs: Inputs, results: Path, method, cfg, out: Path, on_stage: StageHook
           ) -> tuple[Learned, RunLog]:
    """Stage 1: the method's `fit`; a learned reward is kept beside the record (and where the budget keeps learned
    rewards, quick and paper, a half-precision copy that is committed)."""
    seed_everything(job.seed)
    task = Task(
        spec=inputs.spec,
        demos=inputs.demos,
        baseline=baseline(inputs, results) if "baseline" in method.needs else None,
        expert=inputs.expert if "expert_policy" in method.needs else None,
        device=pick_device(),
        workdir=out / "work",
    )
    run_log = RunLog()
    on_stage(f"{job.method}: learning", None, 0)
    learned = method.fit(task, cfg, job.seed, run_log)
    run_log.stop()
    if isinstance(learned.reward, SavableReward):  # kept once the checkpoints are gone (git-ignored: REWARD_FILE)
        learned.reward.save(out / REWARD_FILE)
        if inputs.budget.keep_learned_reward:  # a half-precision copy committed with the record
            learned.reward.save(out / KEPT_REWARD_FILE, half=True)
    return learned, run_log


def diagnose_stage(learned: Learned, inputs: Inputs, results: Path, out: Path, gamma: float) -> Diagnosis:
    """Stage 2: the learned reward, as RL trains on it, scored on held-out expert, random and noisy-expert states,
    and mapped over two state dimensions (reward_map.npz)."""
    if learned.reward is None or learned.reward_source == "env":
        return Diagnosis()
    reward = AsTrained(learned.reward, learned.reward_source)
    held_out, base = held_out_expert(inputs, results), baseline(inputs, results)
    values = reward_diagnostics(reward, held_out, base, noisy_expert(inputs, results), train=inputs.demos,
                                gamma=gamma)
    values |= without_rl_measures(reward, inputs, results, gamma)
    start = held_out.obs[0]  # an initial state the methods never saw
    data = np.concatenate([held_out.obs, base.obs])
    grid = reward_map(reward, inputs.spec, start, inputs.expert, data)
    write_npz(out / "reward_map.npz", grid)
    return Diagnosis(reward, values, str(baseline_path(inputs, results).relative_to(results)), grid, data)


def without_rl_measures(reward: AsTrained, inputs: Inputs, results: Path, gamma: float) -> dict:
    """The measures of a learned reward that reward-learning research uses without RL, over the policy ladder:
    its order of the rungs (`ladder_diagnostics`) and its EPIC distance to the true reward (`epic_diagnostics`,
    where `bench.core.true_rewards` writes the env's reward as a function of the transition)."""
    rungs = policy_ladder(inputs, results)
    values = ladder_diagnostics(reward, rungs, gamma)
    true = observed_true_reward(inputs.spec.env_id, inputs.spec.protocol)
    if true is not None:
        values |= epic_diagnostics(reward, rungs, true, gamma)
    return values


POLICY_MAP_POINTS = 2000
"""At most this many of the trained policy's visited states are kept (evenly spaced) to draw over its reward map."""


def _map_policy_range(diagnosis: Diagnosis, inputs: Inputs, visited: np.ndarray, out: Path) -> None:
    """The reward map again over the range the trained policy reaches as well as the data's (a policy can leave
    every demonstration behind, and there the learned reward is extrapolation), with the policy's states in the
    map's two dimensions, as `policy_*` keys of reward_map.npz."""
    data_map = diagnosis.reward_map
    grid = reward_map(diagnosis.reward, inputs.spec, data_map["start"], inputs.expert, diagnosis.map_states, visited)
    keep = np.linspace(0, len(visited) - 1, min(len(visited), POLICY_MAP_POINTS)).astype(int)
    write_npz(out / "reward_map.npz", {**data_map, **{f"policy_{k}": grid[k] for k in ("x", "y", "reward")},
                                       "policy_states": visited[keep][:, list(inputs.spec.map_dims)]})


def _reinforce(job: Job, inputs: Inputs, learned: Learned, out: Path, algo, on_stage: StageHook) -> Trained:
    """Stage 3: RL on the learned reward (or on the env's own, for the ceiling control); a policy passes through."""
    if learned.reward is None:
        return Trained(learned.policy, RLCost(env_steps=0, wall_s=0.0))
    rl = train_on_reward(inputs.spec, AsTrained(learned.reward, learned.reward_source), inputs.budget.rl_timesteps,
                         job.seed, tensorboard=str(out / "tb"), algo=algo,
                         on_progress=lambda done, total: on_stage(f"{job.method}: RL", total, done),
                         checkpoint=out / "work" / "rl")
    cost = RLCost(env_steps=rl.env_steps, wall_s=rl.wall_s, reward_source=learned.reward_source,
                  resumed_at_step=rl.resumed_at, replay_buffer_refilled_at=rl.refilled_at,
                  resumed_inexactly_at=rl.inexact_at,
                  tally=RLSteps(**rl.tally.to_dict()))
    return Trained(rl.policy, cost, rl.curve)


def run_stages(
    job: Job, inputs: Inputs, results: Path, method, config: dict, out: Path, sweep, on_stage: StageHook,
    stages: Stages, learn: Callable[[], tuple[Learned, RunLog]], reward_from: str | None = None,
) -> RunRecord:
    """One job as its stages: learn → diagnose → (reward-only: stop) → RL → evaluate → record. `learn` is the
    first stage: the method's `fit` (`learn_stage`), or loading a reward another run learned
    (`saved_rewards.run_on_saved_reward`)."""
    # TensorBoard logs of a killed attempt would mix with this one's (so TensorBoard shows the last attempt only;
    # curves.json has the whole run); work/ keeps the methods' and RL's checkpoints.
    shutil.rmtree(out / "tb", ignore_errors=True)
    attempts = _start_attempt(out, inputs.budget.protocol)
    algo = inputs.budget.rl_for(inputs.spec)
    gamma = algo.hyperparams.get("gamma", 0.99)  # 0.99: SB3's default for PPO and TD3
    learned, run_log = learn()
    diagnosis = diagnose_stage(learned, inputs, results, out, gamma)
    if stages == "reward" and learned.reward is not None:
        return _finish(out, job, inputs, config, attempts, method, run_log, diagnosis, sweep)
    trained = _reinforce(job, inputs, learned, out, algo, on_stage)
    t0 = time.monotonic()
    on_stage(f"{job.method}: evaluation", None, 0)
    result = evaluate(trained.policy, inputs.spec, config["eval_episodes"], job.seed, reward=diagnosis.reward,
                      gamma=gamma)
    if result.visited is not None and diagnosis.reward_map is not None:
        _map_policy_range(diagnosis, inputs, result.visited, out)
    return _finish(out, job, inputs, config, attempts, method, run_log, diagnosis, sweep, trained, result,
                   eval_wall_s=time.monotonic() - t0, reward_from=reward_from)


def _finish(out: Path, job: Job, inputs: Inputs, config: dict, attempts: list[dict], method, run_log: RunLog,
            diagnosis: Diagnosis, sweep: dict | None, trained: Trained | None = None,
            evaluation: EvalResult | None = None, eval_wall_s: float = 0.0, reward_from: str | None = None
            ) -> RunRecord:
    """Write a run's curves and its record (last: the run counts as finished only now), then drop its
    checkpoints. A reward-only run (no `trained`, no `evaluation`) has no RL and no score."""
    curves = dict(run_log.curves)
    if trained is not None and trained.curve is not None:
        curves["rl_true_return"] = trained.curve
    # Compact: a paper-budget run logs ~10^5 points per curve, and indented JSON of them passes 8 MB.
    write_json(out / "curves.json", curves, indent=None)
    values = {**run_log.metrics, **diagnosis.values}  # the shared diagnostics win a name clash
    if evaluation is not None and evaluation.learned_returns is not None:
        # beside discounted_return_expert/_random: the reward's own verdict on the trained policy
        values["discounted_return_policy"] = float(np.mean(evaluation.learned_returns))
    whole = evaluation is not None
    record = _record(
        job, inputs, config, attempts,
        stages="rl" if reward_from else "all" if whole else "reward",
        reward_from=reward_from,
        dir=out,
        needs=sorted(method.needs),
        eval=Evaluation.of(evaluation) if whole else None,
        diagnostics=Diagnostics(**values),
        baseline_source=diagnosis.baseline_source,
        sweep=Sweep(**sweep) if sweep is not None else None,
        cost=Cost(reward_or_policy_learning=StageCost(env_steps=run_log.env_steps, wall_s=run_log.wall_s),
                  rl=trained.cost if whole else None, eval=EvalCost(wall_s=eval_wall_s) if whole else None),
    )
    record.write(out)
    shutil.rmtree(out / "work", ignore_errors=True)  # checkpoints: a finished run never resumes
    return record
