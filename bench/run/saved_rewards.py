"""What is done later with the reward a finished run learned: RL on it for another length (`bench rl-length`),
learning it again where this machine lacks it (checked against the record), and adding to the record the reward
diagnostics introduced after the run finished (`bench backfill`). A finished run's record is never rewritten but
for the diagnostics it gains."""

from __future__ import annotations

import dataclasses
import shutil
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from bench.core.config import build_config, load_budget
from bench.core.errors import BenchError
from bench.core.seeding import seed_everything
from bench.core.store import KEPT_REWARD_FILE, RECORD, REWARD_FILE, config_hash, cpu_name, run_dir
from bench.run.inputs import Inputs, Job, episodes_to_evaluate, peek, policy_ladder, prepare
from bench.run.keys import JobPlan, rl_key
from bench.run.pipeline import (
    StageHook,
    diagnose_stage,
    learn_stage,
    no_stage,
    once,
    run_stages,
    without_rl_measures,
)
from bench.run.record import RunRecord
from bench.stages.diagnostics import fall_diagnostics, ladder_rewards
from bench.stages.reward_env import AsTrained
from methods import get_method
from methods.base import Learned, RunLog, load_reward


def saved_reward_dir(source: RunRecord, rl_timesteps: int, inputs: Inputs, results: Path) -> tuple[dict, Path]:
    """The run key data and directory of RL for `rl_timesteps` steps on the reward `source` learned: its own key
    (the source run, the RL settings, the evaluation), beside the source run's directory."""
    budget = dataclasses.replace(inputs.budget, rl_timesteps=rl_timesteps)
    key_data = {
        "reward_from": str(source.dir.relative_to(results)),
        **rl_key(get_method(source.method), dataclasses.replace(inputs, budget=budget)),
        "eval_episodes": episodes_to_evaluate(inputs.spec, inputs.budget),
        "stages": "rl",
    }
    return key_data, run_dir(results, source.method, source.env, source.budget, source.seed, config_hash(key_data))


REPRODUCED_DIAGNOSTICS = ("auc_reward_expert_vs_random", "auc_f_expert_vs_random")
"""What a relearned reward must match in its run's record to count as the same reward."""


def relearn_reward(source: RunRecord, inputs: Inputs, results: Path, on_stage: StageHook = no_stage) -> None:
    """Learn a finished run's reward again where this machine lacks its `reward.pt` (git-ignored, so lost with the
    machine): the record's own method config, inputs and seed, in the run's work/ (resumable). Kept only if its
    diagnostics equal the record's (`REPRODUCED_DIAGNOSTICS`): the same reward, or none. The record is untouched."""
    if source.config.get("demos") != inputs.demos_source:
        raise BenchError(f"{source.dir.name} learned from {source.config.get('demos')}, the budget now gives "
                         f"{inputs.demos_source}: its reward cannot be learned again")
    method = get_method(source.method)
    cfg = build_config(method.config_cls, source.config.get("method", {}), where=f"method '{source.method}'")
    scratch = source.dir / "work" / "relearn"
    plan = JobPlan(Job(source.method, source.env, source.seed), inputs, results, method, cfg, source.config, scratch)
    learned, _ = learn_stage(plan, on_stage)
    found = diagnose_stage(learned, inputs, results, scratch, gamma=0.99).values  # the AUCs do not depend on γ
    for name in REPRODUCED_DIAGNOSTICS:
        was, now = getattr(source.diagnostics, name), found.get(name)
        if was is not None and (now is None or abs(now - was) > 1e-9):
            shutil.rmtree(source.dir / "work", ignore_errors=True)
            machines = source.machines
            where = (f"it was learned on {', '.join(machines)}, this is {cpu_name()}" if machines
                     and machines != [cpu_name()] else "another commit or machine?")
            raise BenchError(f"learned again, {source.dir.name}'s reward has {name} = {now}, its record {was}: "
                             f"not the same reward ({where}); nothing kept")
    if not (scratch / REWARD_FILE).exists():
        shutil.rmtree(source.dir / "work", ignore_errors=True)
        raise BenchError(_never_saved(source))
    (scratch / REWARD_FILE).replace(source.dir / REWARD_FILE)
    if (scratch / KEPT_REWARD_FILE).exists() and not (source.dir / KEPT_REWARD_FILE).exists():
        (scratch / KEPT_REWARD_FILE).replace(source.dir / KEPT_REWARD_FILE)  # a paper run's, made before it was kept
    shutil.rmtree(source.dir / "work", ignore_errors=True)


@dataclass(frozen=True)
class Backfill:
    """What `backfill_ladder` did: the runs it added the ladder to, those whose reward is not stored here, and
    those it left because their expert is not the one the budget gives today, or is not on this machine (the
    ladder is that expert's; a backfill trains nothing)."""

    added: list[Path]
    no_reward: list[Path]
    other_expert: list[Path]


def backfill_ladder(results: Path) -> Backfill:
    """The policy-ladder diagnostics (`without_rl_measures`: ladder τ, EPIC, the ladder's falls) for every finished
    run with a diagnosed learned reward that lacks any (where only the falls are missing, only they are computed),
    from its stored reward (`reward.pt`, else the half-precision `reward-fp16.pt`: the record then names it in
    `ladder_from`). Only the diagnostics gain fields; the rest of the record is written back as it was
    (atomically: a record is never half-written)."""
    added, no_reward, other_expert = [], [], []
    for path in sorted((results / "runs").glob(f"*/*/*/*/{RECORD}")):
        record = RunRecord.load(path.parent)
        d = record.diagnostics
        measured = d.ladder_true_return is not None and d.epic_true_reward_exact is not None
        if d.auc_reward_expert_vs_random is None or d.gamma is None or (measured and d.ladder_falls is not None):
            continue
        stored = _stored_reward(path.parent)
        if stored is None:
            no_reward.append(path.parent)
            continue
        inputs = _inputs_as_recorded(record, results)
        if inputs is None:
            other_expert.append(path.parent)
            continue
        reward = AsTrained(load_reward(path.parent / stored), _trained_on(record))
        if measured:  # only the ladder's falls are new: τ and EPIC stay as computed
            rungs = policy_ladder(inputs, results)
            values = fall_diagnostics(rungs, ladder_rewards(reward, rungs))
        else:
            values = without_rl_measures(reward, inputs, results, d.gamma)
        diagnostics = d.model_copy(update={**values, "ladder_from": d.ladder_from if measured else stored})
        record.model_copy(update={"diagnostics": diagnostics}).write(path.parent)
        added.append(path.parent)
    return Backfill(added, no_reward, other_expert)


@dataclass(frozen=True)
class Relearned:
    """What `relearn_missing` did: the runs whose reward it learned again (now stored beside the record, and the
    half-precision copy where the budget keeps one), and those it could not, with the one-line reason."""

    relearned: list[Path]
    failed: list[tuple[Path, str]]


def relearn_missing(results: Path, wanted: Callable[[RunRecord], bool] | None = None,
                    on_stage: StageHook = no_stage) -> Relearned:
    """For every finished run with a diagnosed learned reward that is not stored here (where given, only those
    `wanted` says yes to: the caller's choice of methods, envs, budgets, settings): learn it again with
    `relearn_reward` (the record's config, inputs and seed; kept only where its AUCs equal the record's), so that
    `backfill_ladder` can add the diagnostics introduced after it. Trains no expert: a run whose inputs are not on
    this machine is left with its reason, as is one whose attempts ran only on other kinds of CPU (`Attempt.cpu`;
    tried where none is recorded)."""
    relearned, failed = [], []
    for path in sorted((results / "runs").glob(f"*/*/*/*/{RECORD}")):
        record = RunRecord.load(path.parent)
        if (record.diagnostics.auc_reward_expert_vs_random is None or record.sweep is not None
                or record.reward_from is not None or _stored_reward(path.parent) is not None
                or (wanted is not None and not wanted(record))):
            continue
        elsewhere = _learned_elsewhere(record)
        if elsewhere is not None:
            failed.append((path.parent, elsewhere))
            continue
        inputs = _inputs_as_recorded(record, results)
        if inputs is None:
            failed.append((path.parent, "its expert or demonstrations are not the budget's today, or not here"))
            continue
        try:
            relearn_reward(record, inputs, results, on_stage)
        except BenchError as e:
            failed.append((path.parent, str(e)))
            continue
        relearned.append(path.parent)
    return Relearned(relearned, failed)


def _stored_reward(run: Path) -> str | None:
    """The file a finished run's learned reward is stored in here: `reward.pt`, else the half-precision copy."""
    return next((f for f in (REWARD_FILE, KEPT_REWARD_FILE) if (run / f).exists()), None)


def _learned_elsewhere(record: RunRecord) -> str | None:
    """Why a finished run's reward is not worth learning again here: every attempt of it ran on another kind of CPU
    (`Attempt.cpu`), where a seed gives other floating-point results, so its AUCs would not be reproduced and the
    learning (up to an hour) would be thrown away. None where one ran here, or none is recorded (then it is tried)."""
    machines, here = record.machines, cpu_name()
    if machines and here not in machines:
        return (f"learned on {', '.join(machines)}, this is {here}: a seed reproduces a reward only on its own kind "
                "of machine; relearn it there")
    return None


def _inputs_as_recorded(record: RunRecord, results: Path) -> Inputs | None:
    """The shared inputs of a finished run where they are on this machine and the expert is still the one it used
    (`peek`: never trains or collects); None otherwise."""
    inputs = peek(record.env, load_budget(record.budget, {"protocol": record.protocol}), results)
    return inputs if inputs is not None and record.config.get("expert") == inputs.expert_name else None


def _trained_on(record: RunRecord) -> str:
    """The quantity of its learned reward a finished run's RL trained on (r̃, shaped, logit): as its RL logged it,
    else as its method config says (records made before RL logged it)."""
    return (record.cost.rl.reward_source if record.cost.rl and record.cost.rl.reward_source
            else record.config.get("method", {}).get("reward_source", "r"))


def _never_saved(source: RunRecord) -> str:
    return (f"{source.dir.name}: '{source.method}' learns a reward that is not saved (not a "
            "methods.base.SavableReward), so there is none to train RL on again")


def run_on_saved_reward(source_dir: Path, rl_timesteps: int, results: Path, on_stage: StageHook = no_stage,
                        relearn: bool = False) -> RunRecord:
    """RL and evaluation on the reward a finished run learned (its `reward.pt`), for `rl_timesteps` steps,
    without relearning it: how the score on one reward depends on RL's length. The run's record has
    stages "rl" and names the source run (`reward_from`); it stays out of Table 1. `relearn`: where `reward.pt`
    is not on this machine, learn it again first (`relearn_reward`)."""
    source = RunRecord.load(source_dir)
    reward_file = source_dir / REWARD_FILE
    missing = not reward_file.exists()
    if missing and not relearn:
        raise BenchError(f"{reward_file} is not on this machine (git-ignored, or never saved where the method's "
                         f"reward is not a SavableReward): `bench rl-length {source_dir} --relearn …` learns it "
                         "again (checked against the record's AUCs) before RL, or says it saves none")
    if missing and (elsewhere := _learned_elsewhere(source)) is not None:  # before `prepare`: it may train an expert
        raise BenchError(f"{source_dir.name}: {elsewhere}")
    inputs = prepare(source.env, load_budget(source.budget, {"protocol": source.protocol}), results)
    if missing:
        relearn_reward(source, inputs, results, on_stage)
    key_data, out = saved_reward_dir(source, rl_timesteps, inputs, results)
    # after the env's own overrides (prepare applies them), so that nothing replaces the steps asked for
    inputs = dataclasses.replace(inputs, budget=dataclasses.replace(inputs.budget, rl_timesteps=rl_timesteps))
    trained_on = _trained_on(source)

    def load() -> tuple[Learned, RunLog]:
        seed_everything(source.seed)  # where `learn_stage` seeds before fitting: RL then starts as in any run
        run_log = RunLog()  # nothing is learned here: zero cost
        run_log.stop()
        return Learned(reward=load_reward(reward_file), reward_source=trained_on), run_log

    plan = JobPlan(Job(source.method, source.env, source.seed), inputs, results, get_method(source.method), None,
                   {**key_data, "method": source.config.get("method", {})}, out, reward_from=key_data["reward_from"])
    return once(out, lambda: run_stages(plan, load, on_stage))
