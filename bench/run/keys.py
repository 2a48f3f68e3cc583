"""What names a run: its run key (the method config and every shared setting its result depends on) and its run
directory; a finished run is found by its key. The report reads keys and settings from here, never from the
orchestration."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

from bench.core.config import Budget, build_config, config_dict, run_key_config
from bench.core.envs import EnvSpec
from bench.core.protocols import protocol_of
from bench.core.store import (
    RECORD,
    as_written,
    config_hash,
    run_dir,
)
from bench.run.inputs import Inputs, Job, env_spec, episodes_to_evaluate
from bench.stages.experts import expert_key
from methods import get_method
from methods.base import report_info

REFERENCE_ROWS = ("expert", "random")


def reference_dir(row: str, env_id: str, seed: int, inputs: Inputs, results: Path) -> tuple[dict, Path]:
    """An Expert or Random row's key data and run directory."""
    cfg = {"eval_episodes": episodes_to_evaluate(inputs.spec, inputs.budget),
           "expert": inputs.expert_name if row == "expert" else None, **_protocol_key(inputs.budget, inputs.spec)}
    return cfg, run_dir(results, row, env_id, inputs.budget.name, seed, config_hash(cfg))


def job_out_dir(job: Job, inputs: Inputs, results: Path, stages: Stages = "all") -> Path:
    """Where a job's record is, or will be: a reference row's or a method's run directory."""
    if job.method in REFERENCE_ROWS:
        return reference_dir(job.method, job.env_id, job.seed, inputs, results)[1]
    return plan_job(job, inputs, results, stages=stages).out


def run_status(out: Path) -> str:
    """A job's run directory (`job_out_dir`): "finished", "partial" (a killed attempt left checkpoints: a rerun
    continues them) or "to run"."""
    if (out / RECORD).exists():
        return "finished"
    return "partial" if (out / "work").exists() else "to run"


def method_config(name: str, budget: Budget, extra: dict | None = None, method: Any = None):
    """The method's config under a budget: paper defaults, then the budget's table for the method it derives
    from (`config_from`, for variants), then its own table, then `extra` (a sweep point). `method`: the method
    where the caller has looked it up already."""
    method = method or get_method(name)
    overrides = {**budget_method_overrides(name, budget, method), **(extra or {})}
    return build_config(method.config_cls, overrides, where=f"method '{name}'")


def budget_method_overrides(name: str, budget: Budget, method: Any = None) -> dict:
    """The fields a budget sets for a method: its table for the method the method derives from (`config_from`, for
    variants), then the method's own table, which wins."""
    method = method or get_method(name)
    return {**budget.method_overrides(getattr(method, "config_from", name)), **budget.method_overrides(name)}


def _protocol_key(budget: Budget, spec: EnvSpec) -> dict:
    """The protocol enters a run key only where it names its runs (not `paper`), so that the records made before the protocol
    became an axis keep their keys (the rule `option_added_later` gives method configs); an env whose `fixed`
    semantics were revised adds them (`fixed_env`), so that nothing made at the earlier ones is skipped as finished."""
    if not protocol_of(budget.protocol).names_runs:
        return {}
    return {"protocol": budget.protocol, **_fixed_env_key(spec.under(budget.protocol))}


def _fixed_env_key(spec: EnvSpec) -> dict:
    revised = spec.revised_fixed_env
    return {} if revised is None else {"fixed_env": revised.tag}


def rl_key(method, inputs: Inputs) -> dict:
    """The RL settings, part of the key of a method whose reward RL trains on. A method that returns a policy runs
    no RL, so its key leaves them out and a change of RL settings reruns nothing of it."""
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


def learns_reward(name: str) -> bool:
    """Whether a method returns a reward it learned (not a policy, not a control's given reward), as it declares
    (`ReportInfo`)."""
    return report_info(type(get_method(name))).learns_reward


Stages = Literal["all", "reward"]
"""Which stages a job runs: "all" (the grid), or "reward" — reward learning and the reward diagnostics without
RL or evaluation (ablations of a learned reward; such records stay out of Table 1)."""


@dataclass(frozen=True)
class JobPlan:
    """One method job resolved once, from which every stage reads: the method (looked up once) and its config, the
    record's `config` (the run key's data with the full method config), the run directory, and what it runs on."""

    job: Job
    inputs: Inputs
    results: Path
    method: Any
    cfg: Any
    config: dict
    out: Path
    stages: Stages = "all"
    sweep: dict | None = None
    reward_from: str | None = None
    """RL on another run's saved reward (`saved_rewards.run_on_saved_reward`): that run's directory."""


def plan_job(job: Job, inputs: Inputs, results: Path, sweep: dict | None = None, stages: Stages = "all") -> JobPlan:
    """A method job's plan: its config, run key and run directory (where its record is, or will be)."""
    method = get_method(job.method)
    budget = inputs.budget
    cfg = method_config(job.method, budget, {sweep["param"]: sweep["value"]} if sweep is not None else None, method)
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
    out = run_dir(results, job.method, job.env_id, budget.name, job.seed, config_hash(key_data))
    return JobPlan(job, inputs, results, method, cfg, {**key_data, "method": config_dict(cfg)}, out, stages, sweep)
