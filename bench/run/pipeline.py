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

import numpy as np

from bench.core import demos as demos_mod
from bench.core.errors import BenchError
from bench.core.policies import Policy, RandomPolicy
from bench.core.seeding import (
    seed_everything,
)
from bench.core.store import (
    KEPT_REWARD_FILE,
    RECORD,
    REWARD_FILE,
    attempt,
    locked,
    read_json,
    utc_now,
    versions,
    write_json,
    write_npz,
)
from bench.core.true_rewards import observed_true_reward
from bench.run.inputs import (
    Inputs,
    Job,
    baseline,
    baseline_path,
    held_out_expert,
    noisy_expert,
    policy_ladder,
)
from bench.run.keys import JobPlan, Stages, learns_reward, plan_job, reference_dir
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
    epic_diagnostics,
    ladder_diagnostics,
    reward_diagnostics,
    reward_map,
)
from bench.stages.evaluate import EvalResult, evaluate
from bench.stages.reward_env import AsTrained
from bench.stages.rl import train_on_reward
from methods.base import Learned, RunLog, SavableReward, Task
from methods.nets import pick_device

log = logging.getLogger(__name__)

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


StageHook = Callable[[str, int | None, int], None]
"""(stage name, total steps or None, steps done): how a job reports its progress to an inline progress bar."""


def no_stage(name: str, total: int | None, done: int) -> None:
    return None


def run_job(
    job: Job, inputs: Inputs, results: Path, sweep: dict | None = None, on_stage: StageHook = no_stage,
    stages: Stages = "all",
) -> RunRecord:
    """One method on one env with one seed; returns its record (the existing one if already finished).

    `sweep` ({"param": field, "value": v}) sets one method-config field and marks the run as a sweep point.
    """
    if stages == "reward" and not learns_reward(job.method):
        raise BenchError(f"--stages reward diagnoses a learned reward; '{job.method}' learns none")
    plan = plan_job(job, inputs, results, sweep, stages)
    return once(plan.out, lambda: run_stages(plan, lambda: learn_stage(plan, on_stage), on_stage))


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


def learn_stage(plan: JobPlan, on_stage: StageHook = no_stage) -> tuple[Learned, RunLog]:
    """Stage 1: the method's `fit`; a learned reward is kept beside the record (and where the budget keeps learned
    rewards, quick and paper, a half-precision copy that is committed)."""
    job, inputs, results, method, cfg, out = plan.job, plan.inputs, plan.results, plan.method, plan.cfg, plan.out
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


def _reinforce(plan: JobPlan, learned: Learned, algo, on_stage: StageHook) -> Trained:
    """Stage 3: RL on the learned reward (or on the env's own, for the ceiling control); a policy passes through."""
    if learned.reward is None:
        return Trained(learned.policy, RLCost(env_steps=0, wall_s=0.0))
    job, inputs, out = plan.job, plan.inputs, plan.out
    rl = train_on_reward(inputs.spec, AsTrained(learned.reward, learned.reward_source), inputs.budget.rl_timesteps,
                         job.seed, tensorboard=str(out / "tb"), algo=algo,
                         on_progress=lambda done, total: on_stage(f"{job.method}: RL", total, done),
                         checkpoint=out / "work" / "rl")
    cost = RLCost(env_steps=rl.env_steps, wall_s=rl.wall_s, reward_source=learned.reward_source,
                  resumed_at_step=rl.resumed_at, replay_buffer_refilled_at=rl.refilled_at,
                  resumed_inexactly_at=rl.inexact_at,
                  tally=RLSteps(**rl.tally.to_dict()))
    return Trained(rl.policy, cost, rl.curve)


@dataclass(frozen=True)
class Scored:
    """What RL and the evaluation produced (a reward-only run has neither)."""

    trained: Trained
    evaluation: EvalResult
    eval_wall_s: float


def run_stages(plan: JobPlan, learn: Callable[[], tuple[Learned, RunLog]], on_stage: StageHook = no_stage
               ) -> RunRecord:
    """One job as its stages: learn → diagnose → (reward-only: stop) → RL → evaluate → record. `learn` is the
    first stage: the method's `fit` (`learn_stage`), or loading a reward another run learned
    (`saved_rewards.run_on_saved_reward`)."""
    job, inputs, results, out = plan.job, plan.inputs, plan.results, plan.out
    # TensorBoard logs of a killed attempt would mix with this one's (so TensorBoard shows the last attempt only;
    # curves.json has the whole run); work/ keeps the methods' and RL's checkpoints.
    shutil.rmtree(out / "tb", ignore_errors=True)
    attempts = _start_attempt(out, inputs.budget.protocol)
    algo = inputs.budget.rl_for(inputs.spec)
    gamma = algo.hyperparams.get("gamma", 0.99)  # 0.99: SB3's default for PPO and TD3
    learned, run_log = learn()
    diagnosis = diagnose_stage(learned, inputs, results, out, gamma)
    if plan.stages == "reward" and learned.reward is not None:
        return _finish(plan, attempts, run_log, diagnosis)
    trained = _reinforce(plan, learned, algo, on_stage)
    t0 = time.monotonic()
    on_stage(f"{job.method}: evaluation", None, 0)
    result = evaluate(trained.policy, inputs.spec, plan.config["eval_episodes"], job.seed, reward=diagnosis.reward,
                      gamma=gamma)
    if result.visited is not None and diagnosis.reward_map is not None:
        _map_policy_range(diagnosis, inputs, result.visited, out)
    return _finish(plan, attempts, run_log, diagnosis, Scored(trained, result, time.monotonic() - t0))


def _finish(plan: JobPlan, attempts: list[dict], run_log: RunLog, diagnosis: Diagnosis, scored: Scored | None = None
            ) -> RunRecord:
    """Write a run's curves and its record (last: the run counts as finished only now), then drop its
    checkpoints. A reward-only run (no `scored`) has no RL and no score."""
    out, reward_from, sweep = plan.out, plan.reward_from, plan.sweep
    trained, evaluation = (scored.trained, scored.evaluation) if scored else (None, None)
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
        plan.job, plan.inputs, plan.config, attempts,
        stages="rl" if reward_from else "all" if whole else "reward",
        reward_from=reward_from,
        dir=out,
        needs=sorted(plan.method.needs),
        eval=Evaluation.of(evaluation) if whole else None,
        diagnostics=Diagnostics(**values),
        baseline_source=diagnosis.baseline_source,
        sweep=Sweep(**sweep) if sweep is not None else None,
        cost=Cost(reward_or_policy_learning=StageCost(env_steps=run_log.env_steps, wall_s=run_log.wall_s),
                  rl=trained.cost if whole else None, eval=EvalCost(wall_s=scored.eval_wall_s) if whole else None),
    )
    record.write(out)
    shutil.rmtree(out / "work", ignore_errors=True)  # checkpoints: a finished run never resumes
    return record
