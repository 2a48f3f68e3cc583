"""Which finished runs were made at the settings every method of their env shares today (`SHARED_SETTINGS`: the
expert, and the RL on learned rewards) and at the method settings their budget gives the env today, and how the
others differ. Scores made at other settings never share a table with today's; a learned reward's diagnostics do
not depend on the RL settings, so they still count."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from functools import cache

from bench.core.config import Budget, config_dict, fields_never_in_run_key, load_budget
from bench.core.envs import get_spec
from bench.core.errors import BenchError
from bench.core.protocols import protocol_of
from bench.core.store import as_written
from bench.run.keys import SHARED_SETTINGS, method_config, shared_settings
from bench.run.record import RunRecord
from methods import available

FIRST_FIXED_ENV = "no termination (terminate_when_unhealthy=False)"
"""What a `fixed` record keyed without `fixed_env` ran on an env whose `fixed` semantics were revised since: the
first ones (Hopper's and Walker2d's, the only envs revised: `bench.core.envs.NoTermination`)."""


ENVS_OWN = "the env's own"
"""What an RL record keyed without `absorbing_in_rl` ran: RL met the absorbing state as its env's `fixed` env does."""


@dataclass(frozen=True)
class OtherSettings:
    """How one record's shared settings differ from those its budget gives its env today."""

    text: str
    """"field: the run's → the budget's; …" (a mapping field: one entry per key that differs)."""
    rl_only: bool
    """Only the RL settings differ: the run learned the reward today's settings learn (same expert and demos)."""


def settings_changes(record: RunRecord) -> OtherSettings | None:
    """None when the record's shared settings are today's (or its budget or env is not a built-in one, whose
    settings the report cannot know)."""
    now = settings_now(record.budget, record.protocol, record.env)
    if now is None:
        return None
    diffs: dict[str, list[str]] = {}
    for name in SHARED_SETTINGS:
        # A field the record holds as None does not apply to it (the random policy's expert, a policy's RL).
        ran, today = record.config.get(name), now.get(name)
        if name == "rl_algo" and "rl_hyperparams" in record.config:
            ran, today = ran or "–", today or "–"  # keyed only when named; absent: the env spec's own RL
        if name == "fixed_env" and protocol_of(record.protocol).fixed_horizon:
            ran, today = ran or FIRST_FIXED_ENV, today or FIRST_FIXED_ENV  # keyed only where revised
        if name == "absorbing_in_rl" and protocol_of(record.protocol).fixed_horizon and "rl_hyperparams" in record.config:
            ran, today = ran or ENVS_OWN, today or ENVS_OWN  # keyed only where a budget overrides the env's own
        if ran is not None and (ran := as_written(ran)) != today:
            diffs[name] = _differences(name, ran, today)
    if "rl_algo" in diffs:
        diffs.pop("rl_hyperparams", None)  # another algorithm: its hyperparameters are its own, not a change
    if method_diffs := _method_differences(record):
        diffs["method"] = method_diffs
    if not diffs:
        return None
    return OtherSettings("; ".join(d for ds in diffs.values() for d in ds), not diffs.keys() & {"expert", "method", "fixed_env"})


def method_changes(record: RunRecord) -> dict[str, tuple]:
    """field → (the run's value, today's) for each method field the run ran otherwise than its budget configures
    the method for its env today: a field the budget has since changed (e.g. quick's generator for GAIL on a
    continuous env) or one set away from it by `--set`/`--config` (an ablation). A field absent from an older record
    had its default then. Left out: a sweep's own field (the sweep's), the method's speed options (reported as
    deviations of the faithful method) and fields that never enter a run key. Empty for a method not installed."""
    method = available().get(record.method)
    ran = record.config.get("method")
    if method is None or not isinstance(ran, dict):
        return {}
    swept = {record.sweep.param: record.sweep.value} if record.sweep else {}
    cfg = method_config(record.method, budget_now(record.budget, record.protocol, record.env), swept)
    today, defaults = config_dict(cfg), config_dict(method.config_cls())
    ignored = {*swept, *getattr(cfg, "speed_options", ()), *fields_never_in_run_key(cfg)}
    return {k: (ran.get(k, defaults[k]), today[k]) for k in sorted(today.keys() - ignored)
            if as_written(ran.get(k, defaults[k])) != as_written(today[k])}


def _method_differences(record: RunRecord) -> list[str]:
    """`methods.<name>.<field>: the run's → today's` per `method_changes`: an ablation run through RL is not the
    method's Table 1 run, which it would otherwise replace as the later record of the same seed."""
    return [f"methods.{record.method}.{k}: {_text(ran)} → {_text(today)}"
            for k, (ran, today) in method_changes(record).items()]


def _text(value) -> str:
    return "–" if value is None else str(value)


@cache
def settings_now(budget: str, protocol: str, env: str) -> dict | None:
    try:
        return shared_settings(load_budget(budget, {"protocol": protocol}), env)
    except BenchError:
        return None


@cache
def budget_now(budget: str, protocol: str, env: str) -> Budget:
    """The budget as it is today for `env` (its own overrides applied); known to load (`settings_now` did)."""
    return load_budget(budget, {"protocol": protocol}).for_env(env)


def _differences(name: str, run, now) -> list[str]:
    """`name: run → now` for a value, or for each key of two mappings that differs ("–": absent)."""
    if isinstance(run, dict) and isinstance(now, dict):
        return [f"{name}.{k}: {run.get(k, '–')} → {now.get(k, '–')}" for k in sorted({*run, *now})
                if run.get(k, "–") != now.get(k, "–")]
    return [f"{name}: {run} → {now}"]


def budget_deviations(budgets: list[str], env: str | None = None) -> list[str]:
    """The pipeline-level fields of each budget that differ from the paper budget (RL steps, episodes, ...): for
    one env (its own overrides applied on both sides), or for every env, each env's own overrides listed by env
    (a method's settings there show in its method config, not here)."""
    out = []
    for name in budgets:
        if name == "paper":
            continue
        parts = [", ".join(_pipeline_differences(load_budget(name), load_budget("paper"), env))]
        if env is None:
            for env_id in load_budget(name).envs:
                if per_env := _pipeline_differences(load_budget(name), load_budget("paper"), env_id, only_env=True):
                    parts.append(f"on {env_id}: " + ", ".join(per_env))
        if diffs := "; ".join(p for p in parts if p):
            out.append(f"- `{name}` pipeline: {diffs}")
    return out


def _pipeline_differences(budget: Budget, paper: Budget, env: str | None, only_env: bool = False) -> list[str]:
    """`field` = value (paper value) for each pipeline field that differs; `only_env`: only the fields that the
    env's own table changes from the budget's top level."""
    top = budget
    if env is not None:
        budget, paper = budget.for_env(env), paper.for_env(env)
    fields = [f.name for f in dataclasses.fields(budget) if f.name not in ("name", "description", "methods", "envs", "keep_learned_reward")]
    if only_env:
        fields = [f for f in fields if getattr(budget, f) != getattr(top, f)]
    if env is not None and _used_hyperparams(budget, env) == _used_hyperparams(paper, env):
        fields = [f for f in fields if f != "rl_hyperparams"]  # overrides of an algorithm RL does not use there
    return [f"`{f}` = {getattr(budget, f)} (paper: {getattr(paper, f) or 'the env spec'})" for f in fields
            if getattr(budget, f) != getattr(paper, f)]


def _used_hyperparams(budget: Budget, env: str) -> dict:
    """The budget's hyperparameter overrides for the algorithm its RL uses on `env` (already `for_env`)."""
    return dict(budget.rl_hyperparams.get(budget.rl_for(get_spec(env)).algo, {}))
