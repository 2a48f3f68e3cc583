"""Deviations from the paper: every config field the runs changed, what each method says the paper leaves open,
runs from dirty trees or several machines, and the RL settings of every budget."""

from __future__ import annotations

from collections import Counter, defaultdict
from pathlib import Path

from bench.core.config import config_dict, load_budget
from bench.core.envs import BENCHMARK_ENVS, get_spec
from bench.report.records import (
    Report,
    env_order,
    main_runs,
    method_info,
    methods_where,
    section_key,
)
from bench.report.settings import budget_deviations
from bench.run.record import RunRecord


def render(report: Report) -> list[str]:
    records, results = report.got.records, report.results
    return ["## Deviations from the paper", "",
            "Config fields of the runs above that differ from each method's defaults (the paper's settings):", "",
            *(deviations(records) or ["- none"]), "",
            *dirty_runs(records, results),
            *mixed_machine_runs([*records, *report.got.reward_only, *report.got.on_saved_reward], results),
            *continued_runs(records, results),
            *machines(records),
            *ambiguities(),
            "RL on learned rewards (and on the env's reward, the `env-reward` row), by budget and env: the paper's "
            "PPO/TD3 settings (Tables 2–3) unless a budget names another setup (`rl_algo`) or overrides steps or "
            "hyperparameters; experts use settings that reach expert level on this stack (score cards name them).",
            "", *rl_settings_table(report.budgets), ""]


def rl_settings_table(budgets: tuple[str, ...]) -> list[str]:
    """What RL each budget runs on each benchmark env today, from budgets.toml (both protocols share it)."""
    rows = ["| budget | env | RL | steps | hyperparameters | source |", "|---|---|---|---|---|---|"]
    for name in budgets:
        budget = load_budget(name)
        for env_id in BENCHMARK_ENVS:
            rl = budget.for_env(env_id).rl_for(get_spec(env_id))
            envs = f"{rl.n_envs} env{'s' if rl.n_envs > 1 else ''}"
            algo = ", ".join([rl.algo, envs, *(["VecNormalize"] if rl.normalize else [])])
            hp = ", ".join(f"{k}={v}" for k, v in sorted(rl.hyperparams.items()))
            rows.append(f"| {name} | {env_id} | {algo} | {rl.timesteps:,} | {hp} | {rl.source} |")
    return rows


# How a sentinel default reads in the report (the config keeps the sentinel: it is part of every run's key).
DEFAULT_LABELS = {"noise_std": "env spec, App. B.1"}


def deviations(records: list[RunRecord]) -> list[str]:
    """Each method-config field a grid run used that differs from the method's paper default, per budget, with the
    envs it applies to where not all of the method's (a budget's per-env override, e.g. GAIL's generator on the
    continuous envs); a sweep run's swept value is reported in its Fig. 8 section, not here."""
    from methods import available

    methods = available()
    envs_of: dict[tuple[str, str], set[str]] = defaultdict(set)
    diffs: dict[tuple[str, str], dict[str, set[str]]] = defaultdict(lambda: defaultdict(set))
    for r in main_runs(records):
        cls = methods.get(r.method)
        cfg = r.config.get("method")
        if cls is None or not isinstance(cfg, dict):
            continue
        envs_of[(r.budget, r.method)].add(r.env)
        paper_cls = methods.get(getattr(cls, "config_from", r.method), cls).config_cls  # variants vs the paper
        default = config_dict(paper_cls())
        for k, v in cfg.items():
            d = default.get(k)
            if (list(d) if isinstance(d, tuple) else d) != v:
                diffs[(r.budget, r.method)][f"`{k}` = {v} (paper/default {DEFAULT_LABELS.get(k, d)})"].add(r.env)

    def where(key: tuple[str, str], envs: set[str]) -> str:
        return "" if envs == envs_of[key] else f" on {', '.join(sorted(envs, key=lambda e: env_order({e})))}"

    lines = [f"- `{b}` / {m}: " + ", ".join(text + where((b, m), envs) for text, envs in sorted(v.items()))
             for (b, m), v in sorted(diffs.items())]
    return budget_deviations(sorted({r.budget for r in records})) + lines


def ambiguities() -> list[str]:
    """What each method says the paper leaves open (`ReportInfo.ambiguities`), as the method declares it."""
    out = []
    for m in methods_where(lambda i: bool(i.ambiguities)):
        out += [f"{m}: what the paper leaves open, as the method declares it:", "",
                f"> {method_info(m).ambiguities}", ""]
    return out


def dirty_runs(records: list[RunRecord], results: Path) -> list[str]:
    """Runs an attempt of which ran code with uncommitted changes (their commit does not name all of their code),
    and runs that finished outside a git checkout (no commit names their code: only `versions` does)."""
    def named(runs):
        return ", ".join(f"`{r.dir.relative_to(results)}`" for r in sorted(runs, key=lambda r: str(r.dir)))

    dirty = [r for r in records if r.git_dirty]
    uncommitted = [r for r in records if r.git_commit is None]
    out = []
    if dirty:
        out += ["**Runs made from a tree with uncommitted changes** (the recorded commit does not name all of their "
                f"code; `attempts` in each record says which attempt): {named(dirty)}.", ""]
    if uncommitted:
        out += ["**Runs made outside a git checkout** (no commit names their code, only the package versions in "
                f"each record's `versions`): {named(uncommitted)}.", ""]
    return out


def mixed_machine_runs(records: list[RunRecord], results: Path) -> list[str]:
    """Runs whose attempts ran on more than one kind of CPU (`Attempt.cpu`): resumed elsewhere, such a run is not
    bit-identical to an uninterrupted one (float kernels differ between machines), only equally valid."""
    mixed = sorted(str(r.dir.relative_to(results)) for r in records if len(r.machines) > 1)
    if not mixed:
        return []
    return ["**Runs resumed on another kind of machine** (a seed reproduces a run bit for bit on one kind of CPU, "
            "not across kinds; `attempts` in each record names each attempt's CPU): "
            f"{', '.join(f'`{d}`' for d in mixed)}.", ""]


def continued_runs(records: list[RunRecord], results: Path) -> list[str]:
    """Runs killed and continued (more than one attempt). A stage resumed from a checkpoint that holds its envs and
    RNGs (`bench.core.snapshot`: RL, GAIL's/AIRL's rounds, on MuJoCo and classic-control envs) continues the
    uninterrupted run bit for bit; any other continuation (Box2D envs, checkpoints written before they held the
    envs) restarts the envs from a reset, so from there it follows other trajectories than an uninterrupted run of
    its seed: equally valid, not the same run. Named, with how each resume went where the record says, so that a
    surprising cell can be read against it."""
    continued = sorted((str(r.dir.relative_to(results)), len(r.attempts), _resumes(r)) for r in records
                       if len(r.attempts) > 1)
    if not continued:
        return []
    return [f"**Runs killed and continued** ({len(continued)} of {len(records)}; attempts in brackets). A stage "
            "resumed with its envs and RNGs restored (\"exact\") is the uninterrupted run's; where a resume reset "
            "the envs (\"envs reset\": Box2D, or checkpoints older than that restore), from that step on the run "
            "is not the uninterrupted run of its seed, only an equally valid one; \"learning: not logged\": a "
            "learning stage that steps envs and a record that does not say how it resumed — a GAIL or AIRL run "
            "from before exact round resumes, whose generator's envs were reset if the kill fell in it): "
            f"{', '.join(f'`{d}` ({n}{kind})' for d, n, kind in continued)}.", ""]


def _resumes(record: RunRecord) -> str:
    """How the record's resumes went: RL's (`RLCost.resumed_inexactly_at`) and GAIL's/AIRL's generator's
    (`generator_resumes`, (round, exact)); nothing where the record does not say."""
    parts = []
    if (generator := record.diagnostics.metric("generator_resumes")):
        parts.append("generator: " + ", ".join(f"round {r} {'exact' if exact else 'envs reset'}"
                                                for r, exact in generator))
    elif (learning := record.cost.reward_or_policy_learning) is not None and learning.env_steps:
        # learning that steps envs (GAIL's, AIRL's generator; DAgger's rounds) and logs no resume: a GAIL/AIRL
        # record from before exact round resumes, whose resume, if it fell in that stage, reset the envs
        parts.append("learning: not logged")
    rl = record.cost.rl
    if rl is not None and rl.resumed_at_step:
        if rl.resumed_inexactly_at is None:
            parts.append("RL: envs reset")  # made before exact resumes: every one reset the envs
        elif rl.resumed_inexactly_at:
            parts.append("RL: envs reset at " + ", ".join(f"{s:,}" for s in rl.resumed_inexactly_at))
        else:
            parts.append("RL exact")
    return "".join(f"; {p}" for p in parts)


def machines(records: list[RunRecord]) -> list[str]:
    """Per report section, how many runs each kind of CPU finished (the last attempt's `Attempt.cpu`): seeds and
    protocols of one table can come from different machines, and a chaotic env (BipedalWalker) follows other
    trajectories from the same seed and code on another kind of CPU, so their spread includes the machines'."""
    by_section: dict[str, Counter] = {}
    for r in records:
        cpu = r.attempts[-1].cpu if r.attempts and r.attempts[-1].cpu else "not logged"
        by_section.setdefault(section_key(r), Counter())[cpu] += 1
    if len({cpu for counts in by_section.values() for cpu in counts}) < 2:
        return []
    rows = [f"- `{section}`: " + ", ".join(f"{cpu} {n}" for cpu, n in counts.most_common())
            for section, counts in sorted(by_section.items())]
    return ["**Machines**: runs by the kind of CPU that finished them (a seed reproduces a run bit for bit on one "
            "kind of CPU, not across kinds; each record's `attempts` names the CPU of every attempt, from when it "
            "was first logged):", "", *rows, ""]


