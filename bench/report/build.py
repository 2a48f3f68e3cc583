"""REPORT.md and results/figures/*.png from whatever finished runs exist under results/ (never trains anything).

Sections: Table 1 beside the paper (per budget), the survival-bias control, normalised scores with rliable
aggregates, costs, reward quality without RL, figures (Figs. 3–8, RL learning curves, performance profile),
expert score cards, deviations from the paper, library versions. A corrupted record is named, not fatal.
"""

from __future__ import annotations

import dataclasses
import json
import os
import warnings
from collections import Counter, defaultdict
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from gymnasium import spec as gym_spec

from bench.core.config import Budget, config_dict, load_budget
from bench.core.envs import BENCHMARK_ENVS, SPECS, get_spec
from bench.core.errors import BenchError
from bench.core.store import RECORD, atomic_write, versions
from bench.report.settings import OtherSettings, settings_changes, settings_now
from bench.run.record import Diagnostics, RunRecord
from bench.stages.experts import all_score_cards

REFERENCE_ROWS = {"expert": "Expert", "random": "Random"}
"""The two rows of every table that are not methods, with their paper Table 1 names."""


def _info(name: str):
    """The report's facts about a method, as the method declares them (`methods.base.ReportInfo`); None for the
    reference rows and for a method no longer installed."""
    from methods import available
    from methods.base import report_info

    cls = available().get(name)
    return report_info(cls) if cls is not None else None


def _with(predicate) -> list[str]:
    """The installed methods whose ReportInfo satisfies `predicate`, in report order."""
    from methods import available

    return _ordered(m for m in available() if predicate(_info(m)))


def paper_row(name: str) -> str | None:
    if name in REFERENCE_ROWS:
        return REFERENCE_ROWS[name]
    info = _info(name)
    return info.paper_row if info else None


def _control(kind: str) -> str | None:
    """The method that is the survival or the ceiling control, if one is installed."""
    found = _with(lambda i: i.control == kind)
    return found[0] if found else None


@dataclass
class Collected:
    records: list[RunRecord] = field(default_factory=list)
    problems: list[str] = field(default_factory=list)
    superseded: list[str] = field(default_factory=list)
    """Records left out because a later one of the same run counts (`one_record_per_run`)."""
    other_settings: list[tuple[RunRecord, OtherSettings]] = field(default_factory=list)
    """Records made at other settings (expert, RL, the method's config) than their budget gives today, with how
    they differ (`settings_changes`): kept and listed, never in a table beside today's runs."""
    reward_only: list[RunRecord] = field(default_factory=list)
    """Reward-only runs (`bench run --stages reward`): reward learning and its diagnostics, no RL, no score."""
    on_saved_reward: list[RunRecord] = field(default_factory=list)
    """RL on another run's saved reward (`bench rl-length`): the score against RL's length, never in Table 1."""


def section_of(budget: str, protocol: str) -> str:
    """A report section: one budget under one protocol (`quick`, `quick-fixed`); `paper`-protocol sections keep the
    budget's name, which the figures of records made before the protocol was an axis are named after."""
    return budget if protocol == "paper" else f"{budget}-{protocol}"


def _section(record: RunRecord) -> str:
    return section_of(record.budget, record.protocol)


def collect(results: Path) -> Collected:
    """Every finished record; a corrupted one is listed by path, not fatal. Records made before the protocol was
    an axis ran under `paper`."""
    out = Collected()
    for path in sorted((results / "runs").glob(f"*/*/*/*/{RECORD}")):
        try:
            rec = RunRecord.load(path.parent)
        except (OSError, ValueError) as e:  # pydantic's ValidationError is a ValueError
            out.problems.append(f"{path.relative_to(results)}: unreadable record ({type(e).__name__}: {e})")
            continue
        if rec.reward_only:  # no RL, no score: an ablation of the reward, never in Table 1
            out.reward_only.append(rec)
        elif rec.on_saved_reward:  # another run's reward, RL of another length: not a Table 1 run
            out.on_saved_reward.append(rec)
        else:
            out.records.append(rec)
    changes = {id(r): settings_changes(r) for r in out.records}  # None: today's settings
    out.other_settings = [(r, changes[id(r)]) for r in out.records if changes[id(r)]]
    out.records, superseded = one_record_per_run([r for r in out.records if not changes[id(r)]])
    out.superseded = [f"{old.dir.relative_to(results)}: superseded by {new.dir.relative_to(results)} (same "
                     "method, env, budget, protocol and seed; the later finished record counts)"
                     for old, new in superseded]
    return out


def other_settings_section(other: list[tuple[RunRecord, OtherSettings]]) -> list[str]:
    """The records made at other shared settings, by budget, protocol, env, how they differ and method."""
    if not other:
        return []
    by: dict[tuple, list[RunRecord]] = defaultdict(list)
    for rec, change in other:
        by[(rec.budget, rec.protocol, rec.env, change.text, rec.method)].append(rec)
    lines = ["Finished runs whose expert, RL or method settings are not the ones their budget gives today (made "
             "before the budget changed, or with `--set`/`--config` overrides): kept, and left out of every table above, "
             "since a score at other settings is not comparable with the others'. A run at the budget's settings "
             "has its own run key and never overwrites them.", "",
             "| budget | protocol | env | settings (the run's → the budget's) | method | seeds | score |",
             "|---|---|---|---|---|---|---|"]
    for (budget, protocol, env, change, method), recs in sorted(
            by.items(), key=lambda kv: (kv[0][0], kv[0][1], _env_order({kv[0][2]}), kv[0][3], *_ordered([kv[0][4]]))):
        seeds = ",".join(str(r.seed) for r in sorted(recs, key=lambda r: r.seed))
        lines.append(f"| {budget} | {protocol} | {env} | {change} | {method} | {seeds} | {_cell(recs)} |")
    return lines


def run_identity(record: RunRecord) -> tuple:
    """What Table 1 counts once: one method on one env with one seed, under one budget and protocol (a sweep
    point is its own run)."""
    return (record.method, record.env, record.budget, record.protocol, record.seed, *record.sweep_point)


def one_record_per_run(records: list[RunRecord]) -> tuple[list[RunRecord], list[tuple[RunRecord, RunRecord]]]:
    """The one rule for two finished records of one run (e.g. after a key field changed, the run was redone
    under its new key): the later finished one counts (`finished_at`; records made before it was logged count
    as older, then by directory name), everywhere the report reads records. Returns the records that count and
    (superseded, kept) pairs, which the report names."""
    latest: dict[tuple, RunRecord] = {}
    superseded = []
    for rec in sorted(records, key=lambda r: (r.finished_at or "", str(r.dir))):
        key = run_identity(rec)
        if key in latest:
            superseded.append((latest[key], rec))
        latest[key] = rec
    kept = {id(r) for r in latest.values()}
    return [r for r in records if id(r) in kept], superseded


def _ordered(names) -> list[str]:
    """Reference rows first, then methods by their declared order, then by name."""
    def key(name: str) -> tuple[int, str]:
        if name in REFERENCE_ROWS:
            return list(REFERENCE_ROWS).index(name) - 10, name
        info = _info(name)
        return (info.order if info else 1000), name

    return sorted(set(names), key=key)


def _envs(recs: list[RunRecord]) -> list[str]:
    return _env_order({r.env for r in recs})


def _env_order(present: set[str]) -> list[str]:
    """The benchmark's envs in their fixed order, then any other env by name."""
    return [e for e in BENCHMARK_ENVS if e in present] + sorted(present - set(BENCHMARK_ENVS))


def _cell(recs: list[RunRecord], score=lambda r: r.eval.mean) -> str:
    if not recs:
        return "–"
    means = np.array([score(r) for r in recs])
    eps = "/".join(str(e) for e in sorted({r.eval.n_episodes for r in recs}))
    if len(recs) == 1:  # a spread over one seed is undefined, not zero
        return f"{means[0]:.2f} (n=1×{eps})"
    return f"{means.mean():.2f} ± {means.std():.2f} (n={len(recs)}×{eps})"


def _main_runs(recs: list[RunRecord]) -> list[RunRecord]:
    """Runs of the grid proper (sweep runs are reported in Fig. 8 only)."""
    return [r for r in recs if r.sweep is None]


def table1(records: list[RunRecord], budget: str) -> str:
    recs = _main_runs([r for r in records if _section(r) == budget])
    envs = _envs(recs)
    by = defaultdict(list)
    for r in recs:
        by[(r.method, r.env)].append(r)
    lines = ["| method | " + " | ".join(f"{e} | paper" for e in envs) + " |", "|---|" + "---|---|" * len(envs)]
    for m in _ordered(k[0] for k in by):
        cells = []
        for e in envs:
            paper = SPECS[e].paper_scores.get(paper_row(m) or "") if e in SPECS else None
            cells += [_cell(by[(m, e)]), f"{paper:.2f}" if paper is not None else "–"]
        lines.append(f"| {m} | " + " | ".join(cells) + " |")
    fixed = any(r.protocol == "fixed" for r in recs)
    survival_control, ceiling_control = _control("survival"), _control("ceiling")
    from bench.report.stats import normalise, reference_scores

    ends, _ = reference_scores(recs) if fixed else ({}, {})

    def verdict(control: str, e: str, holds) -> str:
        """Under `fixed`, a control's normalised score against its acceptance bound (`holds(value)`)."""
        if e not in ends:
            return ""
        runs = by[(control, e)]
        value = normalise(float(np.mean([r.eval.mean for r in runs])), ends[e])
        # The bound is on the mean over seeds; a seed past it is named, so a mean that holds cannot hide one.
        outside = [f"seed {r.seed} at {normalise(r.eval.mean, ends[e]):.2f}" for r in sorted(runs, key=lambda r: r.seed)
                   if len(runs) > 1 and not holds(normalise(r.eval.mean, ends[e]))]
        return (f", normalised {value:.2f}: " + ("holds" if holds(value) else "FAILS")
                + (f" (on the mean; alone past the bound: {', '.join(outside)})" if outside else ""))

    survival = [f"{e}: {_cell(by[(survival_control, e)])}"
                f"{verdict(survival_control, e, lambda v: v <= CONTROL_CEILING)}" for e in envs
                if (fixed or get_spec(e).terminates_early) and by[(survival_control, e)]]
    if survival and fixed:
        lines += ["", "Survival control (constant +1 reward, same RL) under the fixed-horizon protocol, where no "
                      "episode ends early: a reward that ranks no state above another gives RL nothing to learn, so "
                      f"this row near Random (normalised ≤ {CONTROL_CEILING}) is the protocol's acceptance test: "
                      + "; ".join(survival) + "."]
    elif survival:
        lines += ["", "Survival-bias control (constant +1 reward, same RL) on envs that end episodes early — "
                      "what a reward earns from termination alone: " + "; ".join(survival) + "."]
    ceiling = [f"{e}: {_cell(by[(ceiling_control, e)])}{verdict(ceiling_control, e, lambda v: v >= RL_FLOOR)}"
               for e in envs if by[(ceiling_control, e)]]
    if ceiling:
        lines += ["", "RL-budget ceiling (env-reward: the same RL and steps on the env's true reward) — about the most "
                      "any learned reward can earn at this budget"
                      + (f"; under `fixed` it must reach normalised ≥ {RL_FLOOR}, or the RL cannot tell a good reward "
                         "from a mediocre one" if fixed else "") + ": " + "; ".join(ceiling) + "."]
    beyond = beyond_survival_table(by, envs)
    if beyond:
        lines += ["", "Return beyond survival, on envs whose true reward pays a bonus for every step upright: the "
                      "score less that bonus over the episode (what the policy earned by moving forward, less its "
                      "control cost), mean ± std over seeds as above. A score near the episode length with ~0 here "
                      "is a policy that stands still until the time limit.", "", beyond]
        off_gait = _ceiling_off_the_experts_gait(by, envs, ceiling_control) if fixed else []
        if off_gait:
            lines += ["", "Under `fixed` the true reward pays forward motion in any posture (only the healthy bonus "
                          "needs the body upright), and the ceiling's own policy earns it mostly unhealthy (torso below the healthy "
                          "height or past the healthy angle, as when fallen): "
                          + "; ".join(off_gait) + ". There its score says what the RL can earn on the true reward, "
                          "not that the RL finds the expert's gait."]
    return "\n".join(lines)


UPRIGHT_SHARE = 0.5
"""A ceiling policy healthy on less than this share of the steps the expert is healthy on moves like no expert."""


def _ceiling_off_the_experts_gait(by: dict, envs: list[str], ceiling_control: str | None) -> list[str]:
    """Envs whose RL-budget ceiling, by the evaluation's summed healthy bonus, is upright on under `UPRIGHT_SHARE`
    of the expert's upright steps, each with both counts."""
    out = []
    for e in envs:
        if _healthy_reward(e) is None:
            continue
        ceiling = [r for r in by.get((ceiling_control, e), []) if r.eval.survival_paid is not None]
        expert = [r for r in by.get(("expert", e), []) if r.eval.survival_paid is not None]
        if not ceiling or not expert:
            continue
        up, up_expert = (float(np.mean([_upright_steps(r) for r in rs])) for rs in (ceiling, expert))
        if up < UPRIGHT_SHARE * up_expert:
            out.append(f"{e}: upright on {up:.0f} of {_mean_length(ceiling):.0f} steps (expert {up_expert:.0f}; "
                       f"n={len(ceiling)} seeds)")
    return out


CONTROL_CEILING = 0.15
"""The most the survival control may score, normalised, under a protocol where survival pays nothing."""
RL_FLOOR = 0.7
"""The least the RL-budget ceiling (RL on the true reward) must score, normalised, under `fixed`: the RL learns the
task at this budget, so a learned reward's score is not capped by the RL."""


def beyond_survival(record: RunRecord) -> float | None:
    """Mean over evaluation episodes of return − the healthy bonus it paid: the bonus the evaluation summed where
    the record has it (either protocol), else healthy_reward × steps paid the bonus (under `paper`: every step but
    the one that ended the episode); None where the env has no such bonus, or under `fixed` without the sum (the
    bonus is then paid only on healthy steps, which the length does not count)."""
    bonus = _healthy_reward(record.env)
    if bonus is None or (record.eval.survival_paid is None and record.protocol != "paper"):
        return None
    return float(np.mean(record.eval.returns)) - bonus * _upright_steps(record)


def _upright_steps(record: RunRecord) -> float:
    """Mean number of evaluation steps the healthy bonus was paid on: the bonus summed ÷ its size where the record
    has the sum, else (under `paper`) every step but the one that ended the episode."""
    ev = record.eval
    if ev.survival_paid is not None:
        return float(np.mean(ev.survival_paid)) / _healthy_reward(record.env)
    return float(np.mean(np.array(ev.lengths) - _terminated(record)))


def _healthy_reward(env: str) -> float | None:
    return SPECS[env].healthy_reward if env in SPECS else None


def beyond_survival_table(by: dict, envs: list[str]) -> str:
    envs = [e for e in envs if _healthy_reward(e) is not None]
    if not envs:
        return ""
    lines = ["| method | " + " | ".join(f"{e} beyond survival | steps upright (length)" for e in envs) + " |",
             "|---|" + "---|---|" * len(envs)]
    for m in _ordered(k[0] for k in by):
        cells = []
        for e in envs:
            recs = [r for r in by[(m, e)] if beyond_survival(r) is not None]
            steps = f"{np.mean([_upright_steps(r) for r in recs]):.0f} ({_mean_length(recs):.0f})" if recs else "–"
            cells += [_cell(recs, beyond_survival), steps]
        if any(c != "–" for c in cells):
            lines.append(f"| {m} | " + " | ".join(cells) + " |")
    return "\n".join(lines) if len(lines) > 2 else ""  # no run to show (e.g. under `fixed`): no empty table


def _with_ci(point_low_high: np.ndarray, seeds: int) -> str:
    point, low, high = point_low_high
    return f"{point:.2f} [{low:.2f}, {high:.2f}]" if seeds > 1 else f"{point:.2f} [–]"


def normalised_section(records: list[RunRecord], budget: str, figures: Path) -> list[str]:
    from bench.report import plots, stats

    recs = _main_runs([r for r in records if _section(r) == budget])
    scores, covered = stats.normalised(recs)
    _, unusable = stats.reference_scores(recs)
    left_out = [f"{e} – ({why})" for e, why in unusable.items() if any(r.env == e for r in recs)]
    if not scores:
        return [f"Normalised scores: – for {'; '.join(left_out)}."] if left_out else []
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", FutureWarning)  # arch, inside rliable: its random_state deprecation
        agg = stats.aggregates(scores)
    lines = ["Normalised score of each run, (its mean return − random) / (expert − random), where expert and random "
             "are the env's means over their seeds of the Expert and Random rows; over the envs each method ran on, "
             "with the seeds it ran on all of them. 95% stratified-bootstrap confidence intervals (rliable, 2000 "
             "resamples; – where one seed gives the bootstrap nothing to resample): they resample the seeds, so "
             "they reflect seed-to-seed variation of reward learning and RL only (one expert, one demonstration "
             "set per env), and with 3 seeds they are narrow. Compare rows only where they cover the same envs."
             + (f" Left out, where expert ≤ random makes a normalised score meaningless: {'; '.join(left_out)}."
                if left_out else ""), "",
             "| method | envs | seeds × envs | mean [95% CI] | IQM [95% CI] |", "|---|---|---|---|---|"]
    for m in _ordered(scores):
        seeds = scores[m].shape[0]
        mean, iqm = (_with_ci(agg[m][k], seeds) for k in ("mean", "iqm"))
        lines.append(f"| {m} | {', '.join(covered[m])} | {seeds} × {scores[m].shape[1]} | {mean} | {iqm} |")
    rank = stats.auc_score_rank_correlation([r for r in recs if r.method in REFERENCE_ROWS  # they normalise
                                             or ((i := _info(r.method)) is not None and i.learns_reward)])
    if rank is not None:
        ci = "" if rank.ci95 is None else f" [95% CI {rank.ci95[0]:.2f}, {rank.ci95[1]:.2f}]"
        within = "; ".join(f"{env} {rho:.2f} ({n} runs)" for env, (rho, n) in rank.by_env.items())
        lines += ["", f"Does this protocol rank rewards? Spearman's ρ over runs between a learned reward's AUC "
                      f"(held-out expert vs random states) and the run's normalised score: **ρ = {rank.rho:.2f}**"
                      f"{ci} over {rank.runs} runs of the reward-learning methods (controls left out; the interval "
                      "resamples runs, 2000 times). Near 0 or below, the score does not follow the reward's quality."
                      + (f" Within each env (pooled, envs where rewards rank well and RL scores well would line up "
                         f"even if neither followed the other inside any env): {within}." if within else "")]
    taus = np.linspace(-0.25, 1.25, 61)
    path = plots.performance_profile(taus, stats.performance_profiles(scores, taus),
                                     figures / f"profile-{budget}.png")
    return [*lines, "", _img(path, figures, "Performance profile")]


def cost_table(records: list[RunRecord], budget: str) -> str:
    section = _main_runs([r for r in records if _section(r) == budget])
    recs = [r for r in section if r.cost.reward_or_policy_learning is not None]
    by = defaultdict(list)
    for r in recs:
        by[(r.method, r.env)].append(r.cost)
    lines = ["| method | env | env steps learning reward/policy | wall s learning | env steps RL | wall s RL |",
             "|---|---|---|---|---|---|"]
    if not by:
        return ""
    for m in _ordered(k[0] for k in by):
        for e in _env_order({k[1] for k in by if k[0] == m}):
            costs = by[(m, e)]
            learn = [c.reward_or_policy_learning for c in costs]
            rl = [c.rl for c in costs]
            lines.append(
                f"| {m} | {e} | {np.mean([c.env_steps for c in learn]):,.0f} | "
                f"{np.mean([c.wall_s for c in learn]):.0f} | {np.mean([c.env_steps if c else 0 for c in rl]):,.0f}"
                f" | {np.mean([c.wall_s if c else 0.0 for c in rl]):.0f} |"
            )
    return "\n".join(lines) + "\n\n" + _cost_total(section)


def _cost_total(recs: list[RunRecord]) -> str:
    """What the section's grid cost in all: the sum of every record's stage wall times (reference rows included),
    the figure a user needs to plan a rerun; the table above gives means per cell."""
    def hours(stage: str, rs: list[RunRecord]) -> float:
        return sum(getattr(getattr(r.cost, stage), "wall_s", 0.0) for r in rs) / 3600

    stages = ("reward_or_policy_learning", "rl", "eval")
    by_seed = defaultdict(list)
    for r in recs:
        by_seed[r.seed].append(r)
    per_seed = ", ".join(f"seed {s} {sum(hours(st, rs) for st in stages):.1f} h ({len(rs)} record{'' if len(rs) == 1 else 's'})"
                         for s, rs in sorted(by_seed.items()))
    learn, rl, ev = (hours(st, recs) for st in stages)
    return (f"Each cell is the mean over its seeds, one torch thread per job. All {len(recs)} records of this section "
            f"sum to **{learn + rl + ev:.1f} h** of wall time (learning {learn:.1f} h, RL {rl:.1f} h, evaluation "
            f"{ev:.1f} h): {per_seed}. Expert training and demonstrations, shared by every seed, are not in it "
            "(Experts).")


def _fmt(x) -> str:
    return f"{x:.2f}" if isinstance(x, int | float) else "–"


def terminated_fraction(record: RunRecord) -> float:
    """Share of the evaluation episodes the env ended (fell, left the track) rather than its time limit."""
    return float(np.mean(_terminated(record)))


def _terminated(record: RunRecord) -> np.ndarray:
    """Per evaluation episode: did the env end it (rather than its time limit)? Read from the record's flags, or for
    runs recorded before they were logged, from lengths short of the time limit."""
    ev = record.eval
    if ev.terminated is not None:
        return np.array(ev.terminated, dtype=bool)
    return np.array(ev.lengths) < gym_spec(record.env).max_episode_steps


def policy_ended(recs: list[RunRecord]) -> str:
    """"terminated share (mean episode length)" of the runs' evaluation episodes, means over the runs: on an env
    that ends episodes early the length says how much of a score is survival. Where episodes absorb (`fixed`
    BipedalWalker) the share of their steps spent absorbing follows: how soon the policy fell."""
    share = np.mean([terminated_fraction(r) for r in recs])
    absorbed = [np.sum(r.eval.absorbing_steps) / np.sum(r.eval.lengths) for r in recs
                if r.eval.absorbing_steps is not None]
    tail = f", {np.mean(absorbed):.0%} absorbing" if absorbed and np.mean(absorbed) > 0 else ""
    return f"{share:.0%} ({_mean_length(recs):.0f}{tail})"


def rl_paid(record: RunRecord) -> str:
    """"absorbing share of RL's training steps (mean reward RL was given on live / absorbing steps)": a learner
    that spends most of its samples absorbing, at a reward that does not vary there, gets little signal."""
    tally = record.cost.rl.tally if record.cost.rl is not None else None
    if tally is None:
        return "–"
    absorbing = f"{tally.reward_mean_absorbing:.3g}" if tally.absorbing_steps else "–"
    return f"{tally.absorbing_share:.0%} ({tally.reward_mean_live:.3g} / {absorbing})"


def _mean_length(recs: list[RunRecord]) -> float:
    """Mean evaluation-episode length, a mean over the runs of each run's mean."""
    return float(np.mean([np.mean(r.eval.lengths) for r in recs]))


def reward_quality(records: list[RunRecord], budget: str) -> str:
    recs = [r for r in _main_runs(records) if _section(r) == budget and r.diagnostics.auc_reward_expert_vs_random is not None]
    if not recs:
        return ""
    lines = ["| method | env | seed | AUC reward | AUC f | mean reward expert | mean reward random | γ-return expert | "
             "γ-return random | γ-return policy | policy terminated (mean length) | RL steps absorbing (reward "
             "live / absorbing) | Pearson | Spearman | ρ distance |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    rank = {m: i for i, m in enumerate(_ordered(r.method for r in recs))}
    for r in sorted(recs, key=lambda r: (rank[r.method], r.env, r.seed)):
        d = r.diagnostics
        lines.append(
            f"| {r.method} | {r.env} | {r.seed} | {_fmt(d.auc_reward_expert_vs_random)} | "
            f"{_fmt(d.auc_f_expert_vs_random)} | {_fmt(d.mean_reward_expert)} | "
            f"{_fmt(d.mean_reward_random)} | {_fmt(d.discounted_return_expert)} | "
            f"{_fmt(d.discounted_return_random)} | {_fmt(d.discounted_return_policy)} | "
            f"{policy_ended([r])} | {rl_paid(r)} | "
            f"{_fmt(d.pearson_true_reward)} | "
            f"{_fmt(d.spearman_true_reward)} | {_fmt(d.spearman_reward_distance)} |"
        )
    flat = [f"{r.method} on {r.env} seed {r.seed}" for r in recs if constant_reward(r)]
    if flat:
        lines += ["", "Learned rewards that came out constant (the same value on every expert and random state): "
                  f"{', '.join(flat)}. A constant reward ranks nothing: where it is positive, RL on it earns what the "
                  "`constant` row earns (survival alone, on an env that ends episodes early); where negative, it "
                  "pays for ending episodes."]
    return "\n".join(lines)


CONSTANT_REWARD_STD = 1e-5
"""A learned reward whose std over the diagnostic states is below this is constant: what varies is float rounding
or weight decay's residue (LogReg-IRL on BipedalWalker-v3, seeds 0-2: 2.3e-7 to 6.7e-7), where the smallest learned
reward that ranks states here varies by 3e-4."""


def constant_reward(record: RunRecord) -> bool:
    """A learned reward with no spread over the diagnostic states (the controls excepted: `constant` is one by
    design, `env-reward` is CartPole's +1): a network that collapsed to its output bias."""
    std = record.diagnostics.reward_std_expert_and_random
    info = _info(record.method)
    return (info is None or info.control is None) and std is not None and std < CONSTANT_REWARD_STD


FIGDIR = "{FIGDIR}"


def _img(path: Path, figures: Path, alt: str) -> str:
    """A Markdown image; `write_report` makes the folder relative to REPORT.md."""
    return f"![{alt}]({FIGDIR}/{path.name})"


def _first(recs: list[RunRecord], method: str, env: str) -> RunRecord | None:
    found = sorted((r for r in recs if r.method == method and r.env == env), key=lambda r: r.seed)
    return found[0] if found else None


def _lift_rows(recs: list[RunRecord], env: str) -> list[dict]:
    """Per reward method (and f where logged) and state dimension: the lift of `lift_by_dimension` in units of
    the score's std over held-out expert and random transitions, averaged over the seeds that logged it."""
    rows = []
    for m in _with(lambda i: i.diagnosed):
        diags = [r.diagnostics for r in recs if r.method == m and r.env == env]
        for lifts_and_std, label in ((lambda d: (d.reward_lift_by_dim, d.reward_std_expert_and_random), m),
                                     (lambda d: (d.f_lift_by_dim, d.f_std_expert_and_random), f"{m}: f")):
            per_seed = [np.asarray(lift) / std for lift, std in map(lifts_and_std, diags)
                        if lift is not None and std is not None and std > 0]
            if per_seed:
                mean = np.mean(per_seed, axis=0)
                rows += [{"score": f"{label} (n={len(per_seed)})", "dim": i, "lift": float(v)}
                         for i, v in enumerate(mean)]
    return rows


def figures_section(records: list[RunRecord], budget: str, results: Path, figures: Path) -> list[str]:
    import pandas as pd

    from bench.core.demos import load as load_demos
    from bench.report import plots

    recs = _main_runs([r for r in records if _section(r) == budget])
    out: list[str] = []
    for env in _envs(recs):
        spec = get_spec(env).under(recs[0].protocol)  # one section: one protocol
        irl = [r for r in (_first(recs, m, env) for m in _with(lambda i: i.kind == "lmdp")) if r]
        for r in (r for r in irl if _info(r.method).generators):  # Figs. 6-7: the methods with generators
            if (r.dir / "curves.json").exists():
                curves = json.loads((r.dir / "curves.json").read_text())
                # the paper's method keeps the file name its figures always had
                suffix = "" if _info(r.method).paper_row else f"-{r.method}"
                p = plots.training_dynamics(curves, f"{r.method} {env} seed {r.seed}",
                                            figures / f"dynamics-{budget}-{env}{suffix}.png")
                out.append(_img(p, figures, f"Figs 6-7 {env} {r.method}"))
        base_src = next((r.baseline_source for r in irl if r.baseline_source), None)
        if irl and base_src and (results / base_src).exists():
            i, j = spec.map_dims
            expert = load_demos(results / irl[0].demos.source, spec).obs[:, [i, j]]
            base = load_demos(results / base_src, spec).obs[:, [i, j]]
            p = plots.state_distribution(expert, base, spec.map_labels, f"{env}: expert vs baseline states",
                                         figures / f"states-{budget}-{env}.png")
            out.append(_img(p, figures, f"Fig 3 {env}"))
        maps = {}
        for r in irl:
            path = r.dir / "reward_map.npz"
            if path.exists():
                with np.load(path, allow_pickle=False) as z:
                    maps[r.method] = {k: z[k] for k in z.files}
        if maps:
            p = plots.reward_maps(maps, spec.map_labels, f"{env}: learned reward at a start state",
                                  figures / f"reward-maps-{budget}-{env}.png")
            out.append(_img(p, figures, f"Figs 4-5 {env}"))
        lifts = _lift_rows(recs, env)
        if lifts:
            p = plots.dimension_lifts(pd.DataFrame(lifts), f"{env}: which dimensions make random states score high",
                                      figures / f"lifts-{budget}-{env}.png")
            out.append(_img(p, figures, f"Dimension lifts {env}"))
        rl = {}
        for m in _with(lambda i: i.diagnosed):
            r = _first(recs, m, env)
            if r and (r.dir / "curves.json").exists():
                rl[m] = json.loads((r.dir / "curves.json").read_text()).get("rl_true_return", [])
        if any(rl.values()):
            p = plots.rl_curves(rl, f"{env}: RL on each learned reward (true return)",
                                figures / f"rl-curves-{budget}-{env}.png")
            out.append(_img(p, figures, f"RL curves {env}"))
    return out


def spec_noise_std(env: str) -> float | None:
    """The one Normal σ of an env's SOLO-IRL noise spec (paper App. B.1), or None where dims differ (BipedalWalker's
    Table 5): where a grid run of the swept method sits on Fig. 8's x axis."""
    from bench.core.envs import NormalNoise

    try:
        dims = get_spec(env).noise.dims
    except BenchError:  # an env this installation cannot build: no default point
        return None
    stds = {d.std for d in dims if isinstance(d, NormalNoise)}
    return stds.pop() if len(stds) == 1 and all(isinstance(d, NormalNoise) for d in dims) else None


def sweep_references() -> list[str]:
    """Horizontal lines of Fig. 8: the env's two ends, the survival-bias control and the RL-budget ceiling."""
    return [*REFERENCE_ROWS, *(c for c in (_control("survival"), _control("ceiling")) if c)]


def _mean_of(values: list[float | None]) -> float | None:
    values = [v for v in values if v is not None]
    return float(np.mean(values)) if values else None


def sweep_section(records: list[RunRecord], figures: Path) -> list[str]:
    """Fig. 8: score against the swept value, one point per value (bars: std over seeds, or over episodes where a
    point has one seed), with the grid's own run of the method at the env spec's noise as the "paper setting"
    point, reference lines from the same env and budget, and the numbers behind the plot (score and the reward
    diagnostics, mean over seeds)."""
    import pandas as pd

    from bench.report import plots

    sweeps = defaultdict(list)
    for r in records:
        if r.sweep is not None:
            sweeps[(r.method, r.env, _section(r), r.sweep.param)].append(r)
    grid = _main_runs(records)
    out = []
    for (method, env, budget, param), recs in sorted(sweeps.items()):
        points = [(float(r.sweep.value), "sweep", r) for r in recs]
        default = spec_noise_std(env) if param == "noise_std" else None
        if default is not None:
            points += [(default, "env spec", r) for r in grid
                       if (r.method, r.env, _section(r)) == (method, env, budget)]
        by_x = defaultdict(list)
        for x, src, r in points:
            by_x[(x, src)].append(r)
        # Bars: the std over seeds where every point has two or more; else (one seed) over evaluation episodes.
        over_seeds = all(len(rs) > 1 for rs in by_x.values())
        bars = "std over seeds" if over_seeds else "std over evaluation episodes (one seed per point)"
        rows = []
        for (x, src), rs in sorted(by_x.items()):
            rs = sorted(rs, key=lambda r: r.seed)
            scores = np.array([r.eval.mean for r in rs])
            episode_std = float(np.mean([r.eval.std for r in rs]))
            rows.append({"noise std": x, "score": scores.mean(), "err": scores.std() if over_seeds else episode_std,
                         "source": src, "runs": rs, "scores": scores, "episode std": episode_std})
        same = [r for r in grid if r.env == env and _section(r) == budget]
        refs = {m: float(np.mean(v)) for m in sweep_references()
                if (v := [r.eval.mean for r in same if r.method == m])}
        p = plots.noise_sweep(pd.DataFrame(rows).drop(columns=["runs", "scores"]), refs, bars,
                              f"{method} on {env} ({budget}): score vs {param}",
                              figures / f"sweep-{method}-{env}-{budget}.png")
        n_spec = sum(row["source"] == "env spec" for row in rows)
        lines = [f"{method} on {env}, budget `{budget}`: {len(recs)} sweep runs (the budget's config with only "
                 f"`{param}` changed)"
                 + (f", and the grid's run at the env spec's σ = {default:.3g} (star)" if n_spec else "")
                 + f"; bars: {bars}; dashed lines: " + ", ".join(f"{m} {v:.2f}" for m, v in refs.items())
                 + " (same env and budget).", "", _img(p, figures, "Fig 8"), "",
                 "| σ | runs | seeds | score (mean ± std over seeds) | std over episodes | AUC reward | AUC f | "
                 "γ-return expert | γ-return random | γ-return policy | policy terminated (mean length) |",
                 "|---|---|---|---|---|---|---|---|---|---|---|"]
        for row in rows:
            rs, scores = row["runs"], row["scores"]
            diags = [r.diagnostics for r in rs]
            spread = f" ± {scores.std():.2f}" if len(rs) > 1 else ""
            cells = [_fmt(_mean_of([pick(d) for d in diags])) for pick in (
                lambda d: d.auc_reward_expert_vs_random, lambda d: d.auc_f_expert_vs_random,
                lambda d: d.discounted_return_expert, lambda d: d.discounted_return_random,
                lambda d: d.discounted_return_policy)]
            lines.append(f"| {row['noise std']:.3g} | {row['source']} | {', '.join(str(r.seed) for r in rs)} | "
                         f"{row['score']:.2f}{spread} | {row['episode std']:.2f} | "
                         + " | ".join(cells) + f" | {policy_ended(rs)} |")
        out += [*lines, ""]
    return out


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


def expert_cards(results: Path) -> str:
    """The score cards, each against 95% of the paper's expert (issue target) and with how training was resumed.
    "Episodes at target" counts the evaluation episodes that reach it on their own: a mean below the target can be
    an expert that is good on most starts and fails outright on a few."""
    lines = ["| env | algorithm | steps | seed | return (mean ± std) | episodes | ≥ 95% of paper's expert | "
             "episodes at target | selection episodes: mean ± std (n, ended early) | train wall time | "
             "resumed at step | replay buffer refilled at | settings | used by |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for c in all_score_cards(results):
        used_by = [b for b in REPORTED_BUDGETS
                   if (now := settings_now(b, "paper", c["env"])) and now["expert"] == c["name"]]
        ev, wall = c["eval"], c.get("train_wall_s")
        paper = SPECS[c["env"]].paper_scores.get("Expert") if c["env"] in SPECS else None
        bar = None if paper is None else 0.95 * paper
        target = "–" if bar is None else f"{'yes' if ev['mean'] >= bar else 'no'} ({bar:.0f})"
        returns = ev.get("returns")
        at_target = "–" if bar is None or not returns else f"{sum(r >= bar for r in returns)}/{len(returns)}"
        refilled = ", ".join(f"{s:,}" for s in c.get("replay_buffer_refilled_at", [])) or "–"
        resumed = f"{c['resumed_at_step']:,}" if c.get("resumed_at_step") else "–"
        sel = c.get("selection")
        selection = (f"{sel['mean']:.2f} ± {sel['std']:.2f} ({sel['n_episodes']}, {len(sel['falls'])})" if sel
                     else "–")
        lines.append(
            f"| {c['env']} | {c['algo']} | {c['timesteps']:,} | {c['seed']} | {ev['mean']:.2f} ± {ev['std']:.2f} "
            f"| {ev['n_episodes']} | {target} | {at_target} | {selection} | {f'{wall:.0f} s' if wall else '–'} "
            f"| {resumed} | {refilled} "
            f"| {c.get('algo_source', '')} | {', '.join(f'`{u}`' for u in used_by) or '–'} |"
        )
    return "\n".join(lines) + (
        "\n\n\"Used by\": the budgets whose runs use this expert (their `expert_seed`). Where an env has several "
        "candidates, the one used was chosen by true return on the selection episodes (`bench experts select`: "
        "seeds no demonstration, diagnostic or grid evaluation uses) — legitimate, since the expert is the data "
        "source, not a method under test.")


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
    for r in _main_runs(records):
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
        return "" if envs == envs_of[key] else f" on {', '.join(sorted(envs, key=lambda e: _env_order({e})))}"

    lines = [f"- `{b}` / {m}: " + ", ".join(text + where((b, m), envs) for text, envs in sorted(v.items()))
             for (b, m), v in sorted(diffs.items())]
    return budget_deviations(sorted({r.budget for r in records})) + lines


def _config_changes(record: RunRecord) -> str:
    """The method-config fields a run set away from its method's defaults (what an ablation changed)."""
    from methods import available

    cls = available().get(record.method)
    cfg = record.config.get("method", {})
    if cls is None:
        return "–"
    default = config_dict(cls.config_cls())
    changed = [f"{k}={v}" for k, v in sorted(cfg.items()) if (list(d) if isinstance(d := default.get(k), tuple)
                                                                else d) != v]
    return ", ".join(changed) or "defaults"


def _top_lift_std_ratios(d: Diagnostics, k: int = 2) -> str:
    """The generator's fake-std ÷ expert-std in the k state dimensions where f's lift is largest: below 1 the
    fakes are under-dispersed exactly where f decides (the mechanism of an inverted reward)."""
    lifts, ratios = d.f_lift_by_dim, d.metric("fake_std_over_expert_std_stage1")  # SOLO-IRL's own metric
    if not lifts or not ratios:
        return "–"
    top = np.argsort(-np.abs(np.asarray(lifts, dtype=float)))[:k]
    return ", ".join(f"dim {i}: {ratios[i]:.2f}" if ratios[i] is not None else f"dim {i}: –" for i in top)


def reward_only_section(records: list[RunRecord]) -> list[str]:
    """Reward-only runs (ablations of a learned reward), one row each: what the run changed, AUC of f and r̃
    (held-out expert vs random states), and the fakes' dispersion where f decides."""
    if not records:
        return []
    lines = ["Reward learning and its diagnostics only (`bench run --stages reward`): no RL, no score, never in "
             "Table 1. AUC 0.5 = chance, < 0.5 = inverted (random states scored above the expert's).", "",
             "| method | env | budget | protocol | seed | config changed | AUC f | AUC r̃ | fake std ÷ expert std "
             "(top-lift dims of f) |", "|---|---|---|---|---|---|---|---|---|"]
    for r in sorted(records, key=lambda r: (r.method, r.env, r.budget, _config_changes(r), r.seed)):
        d = r.diagnostics
        lines.append(f"| {r.method} | {r.env} | {r.budget} | {r.protocol} | {r.seed} | "
                     f"{_config_changes(r)} | {_fmt(d.auc_f_expert_vs_random)} | "
                     f"{'– (stage 1 only)' if r.stage1_only else _fmt(d.auc_reward_expert_vs_random)} | "
                     f"{_top_lift_std_ratios(d)} |")
    return lines


def rl_length_section(saved: list[RunRecord], records: list[RunRecord], results: Path) -> list[str]:
    """Per source run: its own RL steps and score, then each `bench rl-length` run on its saved reward (steps →
    score, its terminated share and the γ-return of the policy's episodes under the reward). A score that falls as
    RL grows longer is RL exploiting the reward better: the reward, not the budget, is then what scores low."""
    if not saved:
        return []
    by_dir = {str(r.dir.relative_to(results)): r for r in records}
    groups = defaultdict(list)
    for r in saved:
        groups[r.reward_from].append(r)
    lines = ["RL on a finished run's saved reward for other numbers of steps (`bench rl-length RUN --timesteps …`; the "
             "reward is not relearned, so only RL's length differs). Each cell: score (policy terminated share, "
             "mean length; γ-return of its episodes under the reward).", "",
             "| source run | RL steps → score |", "|---|---|"]
    for source_dir, runs in sorted(groups.items()):
        source = by_dir.get(source_dir)
        points = [(r.config.get("rl_timesteps", 0), r) for r in runs]
        if source is not None and source.cost.rl is not None:
            points.append((source.config.get("rl_timesteps") or source.cost.rl.env_steps, source))
        cells = [f"{steps:,} → {r.score:.2f} ({policy_ended([r])}; {_fmt(r.diagnostics.discounted_return_policy)})"
                 + (", the run itself" if r is source else "") for steps, r in sorted(points, key=lambda p: p[0])]
        lines.append(f"| `{source_dir}` | " + "; ".join(cells) + " |")
    return lines


def ambiguities() -> list[str]:
    """What each method says the paper leaves open (`ReportInfo.ambiguities`), as the method declares it."""
    out = []
    for m in _with(lambda i: bool(i.ambiguities)):
        out += [f"{m}: what the paper leaves open, as the method declares it:", "",
                f"> {_info(m).ambiguities}", ""]
    return out


def dirty_runs(records: list[RunRecord], results: Path) -> list[str]:
    """Runs an attempt of which ran code with uncommitted changes: their commit does not name all of their code."""
    dirty = sorted(str(r.dir.relative_to(results)) for r in records if r.git_dirty)
    if not dirty:
        return []
    return ["**Runs made from a tree with uncommitted changes** (the recorded commit does not name all of their "
            f"code; `attempts` in each record says which attempt): {', '.join(f'`{d}`' for d in dirty)}.", ""]


def mixed_machine_runs(records: list[RunRecord], results: Path) -> list[str]:
    """Runs whose attempts ran on more than one kind of CPU (`Attempt.cpu`): resumed elsewhere, such a run is not
    bit-identical to an uninterrupted one (float kernels differ between machines), only equally valid."""
    mixed = sorted(str(r.dir.relative_to(results)) for r in records
                   if len({a.cpu for a in r.attempts if a.cpu is not None}) > 1)
    if not mixed:
        return []
    return ["**Runs resumed on another kind of machine** (a seed reproduces a run bit for bit on one kind of CPU, "
            "not across kinds; `attempts` in each record names each attempt's CPU): "
            f"{', '.join(f'`{d}`' for d in mixed)}.", ""]


def machines(records: list[RunRecord]) -> list[str]:
    """Per report section, how many runs each kind of CPU finished (the last attempt's `Attempt.cpu`): seeds and
    protocols of one table can come from different machines, and a chaotic env (BipedalWalker) follows other
    trajectories from the same seed and code on another kind of CPU, so their spread includes the machines'."""
    by_section: dict[str, Counter] = {}
    for r in records:
        cpu = r.attempts[-1].cpu if r.attempts and r.attempts[-1].cpu else "not logged"
        by_section.setdefault(_section(r), Counter())[cpu] += 1
    if len({cpu for counts in by_section.values() for cpu in counts}) < 2:
        return []
    rows = [f"- `{section}`: " + ", ".join(f"{cpu} {n}" for cpu, n in counts.most_common())
            for section, counts in sorted(by_section.items())]
    return ["**Machines**: runs by the kind of CPU that finished them (a seed reproduces a run bit for bit on one "
            "kind of CPU, not across kinds; each record's `attempts` names the CPU of every attempt, from when it "
            "was first logged):", "", *rows, ""]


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
    fields = [f.name for f in dataclasses.fields(budget) if f.name not in ("name", "description", "methods", "envs")]
    if only_env:
        fields = [f for f in fields if getattr(budget, f) != getattr(top, f)]
    if env is not None and _used_hyperparams(budget, env) == _used_hyperparams(paper, env):
        fields = [f for f in fields if f != "rl_hyperparams"]  # overrides of an algorithm RL does not use there
    return [f"`{f}` = {getattr(budget, f)} (paper: {getattr(paper, f) or 'the env spec'})" for f in fields
            if getattr(budget, f) != getattr(paper, f)]


def _used_hyperparams(budget: Budget, env: str) -> dict:
    """The budget's hyperparameter overrides for the algorithm its RL uses on `env` (already `for_env`)."""
    return dict(budget.rl_hyperparams.get(budget.rl_for(get_spec(env)).algo, {}))


REPORTED_BUDGETS = ("quick", "paper")
"""What `bench report` covers unless asked (`--budgets`): smoke numbers mean nothing (CI runs them)."""

PROTOCOL_TEXT = {
    "fixed": "protocol `fixed`: every episode lasts the env's full horizon and none terminates (seals' semantics: "
             "CartPole pays +1 only while in bounds, Hopper/Walker2d their healthy bonus only while healthy, "
             "BipedalWalker absorbs after a fall with reward 0), so a reward cannot score by keeping the agent "
             "alive or by ending the episode",
    "paper": "protocol `paper`: the envs as the paper ran them, episodes end when the agent fails, so any "
             "positive reward pays for survival",
}


def build(results: Path, figures: Path, budgets: tuple[str, ...] = REPORTED_BUDGETS) -> tuple[str, list[str]]:
    got = collect(results)
    got.records = [r for r in got.records if r.budget in budgets]
    sections = [(b, p) for b in budgets for p in ("fixed", "paper")
                if any((r.budget, r.protocol) == (b, p) for r in got.records)]
    parts = [
        "# Benchmark report", "",
        "Generated by `bench report` from the finished runs under `results/`; every number comes from a run "
        "record there. Table cells: mean ± std over seeds of each seed's mean true return "
        "(n = seeds × evaluation episodes per seed; a std of scores, over seeds or over episodes, is the "
        "population std, ddof = 0). \"paper\" is the paper's Table 1 (1000 episodes). "
        "No checkpoint is selected by true reward: every policy is the last one its training produced. "
        "A seed varies reward learning, RL and evaluation; the expert and its demonstrations are the same for every "
        "seed (one expert per env), so the spread is over training runs, not over demonstration sets.", "",
    ]
    if not sections:
        parts += ["No finished runs yet: `bench run …` writes them.", ""]
    for budget, protocol in sections:
        b = section_of(budget, protocol)
        parts += [f"## Budget `{budget}`, protocol `{protocol}`", "", f"Under the {PROTOCOL_TEXT[protocol]}.", "",
                  "### Table 1", "", table1(got.records, b), ""]
        if all(r.method in ("expert", "random") for r in got.records if _section(r) == b):
            parts += ["No method has finished at this budget yet (`bench status` shows the work in progress).", ""]
            continue
        cost, quality = cost_table(got.records, b), reward_quality(got.records, b)
        normalised = normalised_section(got.records, b, figures)
        if normalised:
            parts += ["### Normalised scores", "", *normalised, ""]
        if cost:
            parts += ["### Cost", "", cost, ""]
        if quality:
            parts += ["### Reward quality without RL", "",
                      "ROC-AUC of the learned reward (and of SOLO/LogReg-IRL's f) between held-out expert and "
                      "random-policy transitions (0.5 = chance, < 0.5 = inverted); Pearson/Spearman with the env's "
                      "reward over expert, random and noisy-expert transitions (– where the true reward is "
                      "constant); ρ distance: Spearman of the reward with a state's standardised distance from the "
                      "training demos, over held-out expert and random states (+1: the reward grows with novelty, "
                      "i.e. inverted; – for runs made before it was logged). γ-return: the mean discounted "
                      "learned-reward return (RL's γ) of a held-out expert episode and of a random-policy episode, "
                      "what RL with the env's termination maximises: where a random-policy episode earns more, RL on "
                      "this reward is not pushed toward the expert's behaviour, whatever the AUC says; and of the "
                      "trained policy's evaluation episodes: above the expert's, the reward's optimum is not the "
                      "expert's behaviour (RL found something it pays more for); below it, RL did not optimise the "
                      "reward (– for runs made before it was logged). Policy terminated: the share of its evaluation "
                      "episodes the env ended before the time limit (a fall, the cart off the track), and their mean "
                      "length (under `fixed`, where BipedalWalker absorbs after a fall, the share of their steps "
                      "spent absorbing). RL steps absorbing: the share of RL's training steps in an absorbing "
                      "state, and the mean reward RL was given on live and on absorbing steps (before "
                      "VecNormalize's scaling; – for runs made before it was logged). "
                      "The \"dimension lifts\" figures (under "
                      "Figures) say which state dimensions an inverted reward rewards: per dimension, how much the "
                      "score of held-out expert states changes when that dimension alone takes random-policy "
                      "values, in units of the score's std (runs made before it was logged are left out).", "",
                      quality, ""]
        figs = figures_section(got.records, b, results, figures)
        if figs:
            parts += ["### Figures", "", *[f"{f}\n" for f in figs]]
    from bench.report.demonstrations import data_table
    from bench.report.protocols import protocol_comparison
    from bench.report.reproduction import reproduction_section

    for budget in budgets:
        if comparison := protocol_comparison(got.records, budget):
            parts += [f"## Budget `{budget}`: ranks under `paper` and `fixed`", "",
                      "Per env, each method's normalised score (against that protocol's own expert and random rows; "
                      "the mean over the seeds it ran under both protocols, so a seed run under one alone does not "
                      "pass for a protocol's effect) and its rank among the methods that ran under both protocols at "
                      "today's settings (the same RL); ranks and ρ are of the scores as printed (two decimals), so methods that print the same "
                      "score tie (several rewards at random's level are not ranked by noise); a method that falls "
                      "under `fixed` owed its `paper` rank to what termination pays.", "",
                      *comparison]

    parts += reproduction_section(got.records, [r for r in got.reward_only if r.budget in budgets],
                                  _control("survival"),
                                  [r for r, other in got.other_settings if other.rl_only and r.budget in budgets])
    sweep = sweep_section(got.records, figures)
    if sweep:
        parts += ["## Fig. 8: noise sensitivity", "", *sweep]
    rl_length = rl_length_section([r for r in got.on_saved_reward if r.budget in budgets], got.records, results)
    if rl_length:
        parts += ["## RL length on a saved reward", "", *rl_length, ""]
    reward_only = reward_only_section([r for r in got.reward_only if r.budget in budgets])
    if reward_only:
        parts += ["## Reward-only runs", "", *reward_only, ""]
    parts += ["## Experts", "", expert_cards(results), ""]
    data = data_table([(r.budget, r.protocol, r.env) for r in got.records if r.budget in budgets], results)
    if data:
        parts += ["## Demonstrations and diagnostic data", "", *data, ""]
    parts += ["## Deviations from the paper", "",
              "Config fields of the runs above that differ from each method's defaults (the paper's settings):", "",
              *(deviations(got.records) or ["- none"]), "",
              *dirty_runs(got.records, results),
              *mixed_machine_runs([*got.records, *got.reward_only, *got.on_saved_reward], results),
              *machines(got.records),
              *ambiguities(),
              "RL on learned rewards (and on the env's reward, the `env-reward` row), by budget and env: the paper's "
              "PPO/TD3 settings (Tables 2–3) unless a budget names another setup (`rl_algo`) or overrides steps or "
              "hyperparameters; experts use settings that reach expert level on this stack (score cards name them).",
              "", *rl_settings_table(budgets), ""]
    if got.problems:
        parts += ["## Records that could not be read", "", *[f"- {p}" for p in got.problems], ""]
    other = other_settings_section(got.other_settings)
    if other:
        parts += ["## Records at other settings", "", *other, ""]
    if got.superseded:
        parts += ["## Superseded records", "", "Left out of every table: a later record of the same run counts.", "",
                  *[f"- {p}" for p in got.superseded], ""]
    parts += ["## Library versions (of this report's process)", "", *[f"- {k}: {v}" for k, v in versions().items()],
              ""]
    return "\n".join(parts), got.problems


def write_report(results: Path, out: Path, figures: Path | None = None,
                 budgets: tuple[str, ...] = REPORTED_BUDGETS) -> list[str]:
    """Write REPORT.md (figures beside it under `figures`); returns the problems found (corrupted records)."""
    figures = figures or results / "figures"
    figures.mkdir(parents=True, exist_ok=True)
    text, problems = build(results, figures, budgets)
    text = text.replace(FIGDIR, Path(os.path.relpath(figures.resolve(), out.parent.resolve())).as_posix())
    atomic_write(out, lambda p: p.write_text(text))
    return problems
