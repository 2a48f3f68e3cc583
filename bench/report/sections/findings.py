"""Findings: the report's answers first, every sentence made from the records by a rule stated here.

Per budget × protocol: the best method by IQM of normalised scores among the methods that ran on the same, widest
set of envs (controls excluded and named; the methods left out named with the envs they lack), the methods whose
interval overlaps it or that have no interval, whether the protocol ranks rewards (`stats.RANKS_RULE`), which
measure of a reward computed without RL predicts its score on each env (`measures.RewardMeasure.predicts`), where
the failed learned rewards fail (and whether they pay RL's falls and the policy ladder's), and the controls' status;
then one verdict on whether the paper's own method reproduces, with the numbers it rests on."""

from __future__ import annotations

import warnings
from collections import Counter

import numpy as np

from bench.core.envs import SPECS
from bench.report import stats
from bench.report.fmt import mean_of
from bench.report.measures import (
    AUC,
    CONTROL_CEILING,
    FAILED_BELOW,
    REWARD_MEASURES,
    RL_FLOOR,
    constant_reward,
    control_check,
    correlation_text,
    failure_lies_with,
    pays_the_fall,
    pays_the_ladder_fall,
    reward_rank_correlation,
    terminal_reward_per_step,
)
from bench.report.records import (
    Part,
    Report,
    envs_in,
    method_info,
    one_record_per_run,
    ordered,
    paper_row,
    proposed_method,
    queries_expert,
    run_identity,
    variant,
)
from bench.run.record import RunRecord

REPRODUCES_SHARE = 0.9
"""The paper's method reproduces a Table 1 cell where its `paper`-budget score reaches this share of the paper's
(above the paper's Random row, so that the share is of what the method earned)."""
CHANCE = 0.5


def render(report: Report) -> list[str]:
    lines = ["## Findings", ""]
    for part in report.parts:
        lines += [f"- **{part.title}**:", *[f"  - {sentence}" for sentence in part_findings(report.runs(part), part)]]
    if verdict := reproduction_verdict(report):
        lines += [f"- **Does {proposed_method()} reproduce?** {verdict}"]
    return [*lines, ""] if len(lines) > 2 else []


def _controls(recs: list[RunRecord]) -> set[str]:
    return {r.method for r in recs if (i := method_info(r.method)) is not None and i.control is not None}


def _interval(agg: tuple) -> str:
    point, low, high = agg
    return f"{point:.2f} [{low:.2f}, {high:.2f}]"


def part_findings(recs: list[RunRecord], part: Part) -> list[str]:
    """The sentences of one budget × protocol."""
    scores, covered = stats.normalised(recs)
    controls = _controls(recs)
    oracles = {r.method for r in recs if queries_expert(r.method)}
    out = []
    methods = {m: s for m, s in scores.items() if m not in controls | oracles}
    if methods:
        out.append(_best_sentence(methods, covered))
    if controls:
        out.append(f"Controls, not ranked: {', '.join(ordered(controls))}.")
    if oracles:
        out.append(f"Not ranked, as they query the expert on their own states: {', '.join(ordered(oracles))}.")
    out += _ranking_sentence(recs)
    out += _measure_sentence(recs)
    out += _failure_sentence(recs)
    if part.protocol == "fixed":
        out += _control_status(recs)
    return out


def _best_sentence(methods: dict[str, np.ndarray], covered: dict[str, list[str]]) -> str:
    """The best method by IQM among those that ran on the most envs (rows over other envs are not comparable), the
    ones whose interval overlaps its interval, the ones of one seed (no interval: not separated from it either),
    and the methods left out of the comparison with the envs they lack."""
    # the set of envs that the most methods cover among the widest sets: methods over other envs are not comparable
    sets = Counter(tuple(covered[m]) for m in methods)
    widest = max(sets, key=lambda envs: (len(envs), sets[envs], envs))
    compared = {m: s for m, s in methods.items() if tuple(covered[m]) == widest}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", FutureWarning)
        agg = stats.aggregates(compared)
    best = max(compared, key=lambda m: (agg[m]["iqm"][0], m))
    seeds = compared[best].shape[0]
    envs = ", ".join(widest)
    of = (f"of the {len(compared)} methods that ran on all of them" if len(compared) > 1
          else "the one method that ran on all of them")
    if seeds > 1:
        others = [m for m in ordered(compared) if m != best]
        one_seed = [m for m in others if compared[m].shape[0] == 1]
        with_interval = [m for m in others if m not in one_seed]
        overlap = [m for m in with_interval if agg[m]["iqm"][2] >= agg[best]["iqm"][1]]
        overlapping = ", ".join(f"{m} {_interval(agg[m]['iqm'])}" for m in overlap)
        text = (f"Best by IQM of normalised scores over {envs} ({seeds} seeds), {of}: **{best}** "
                f"{_interval(agg[best]['iqm'])}")
        if with_interval:
            text += (f"; its interval overlaps {overlapping}, so these are not separated from it" if overlap
                     else "; no other method's interval overlaps it")
        if one_seed:
            points = ", ".join(f"{m} {agg[m]['iqm'][0]:.2f}" for m in one_seed)
            text += f"; {points} ran one seed: no interval, so not separated from it either"
    else:
        text = (f"Highest IQM of normalised scores over {envs}, {of}: **{best}** {agg[best]['iqm'][0]:.2f}, from "
                "one seed: no interval, so no method is separated from another")
    lacking: dict[tuple[str, ...], list[str]] = {}  # the envs of `widest` each method has no run on
    for m in ordered(set(methods) - set(compared)):
        lacking.setdefault(tuple(e for e in widest if e not in covered[m]), []).append(m)
    if lacking:
        text += "; not compared, for want of runs on every one of these envs: " + "; ".join(
            f"{', '.join(ms)} (none on {', '.join(missing)})" for missing, ms in lacking.items())
    return text + "."


def _ranking_sentence(recs: list[RunRecord]) -> list[str]:
    rank = reward_rank_correlation(recs)
    if rank is None or not rank.by_env:
        return []
    # an env without an interval (one seed, or too few runs per seed to resample) is neither ranked nor shown not
    # to rank, so it is said apart
    undecided = [e for e, c in rank.by_env.items() if c.ci95 is None]
    decided = {e: c for e, c in rank.by_env.items() if c.ci95 is not None}
    ranked = [e for e, c in decided.items() if c.ranks]
    unranked = [e for e in decided if e not in ranked]
    cis = "; ".join(f"{e} {c.rho:.2f}" + (f" [{c.ci95[0]:.2f}, {c.ci95[1]:.2f}]" if c.ci95 else " [–]")
                    for e, c in rank.by_env.items())
    if decided:
        verdict = (f"it ranks rewards on {', '.join(ranked)}" if ranked else "it ranks rewards on no env")
        verdict += f", not on {', '.join(unranked)}" if unranked and ranked else ""
        if undecided:
            verdict += f"; {_undecided(undecided)}"
    else:
        verdict = _undecided(undecided)
    return [f"By ρ(reward AUC, score) within each env ({cis}), {verdict}{_failures_only(recs, list(rank.by_env))}."]


def _undecided(envs: list[str]) -> str:
    return f"undecided on {', '.join(envs)} (no seed-resampled interval yet)"


def _measure_sentence(recs: list[RunRecord]) -> list[str]:
    """Per env, which measure of a reward computed without RL predicts the score (`RewardMeasure.predicts`: its
    seed-resampled interval wholly on its own side of 0); where several do, the one with the largest ρ on its side,
    and as tied with it those whose ρ prints the same (two decimals). Said only where a measure other than the AUC
    has a ρ on some env (the AUC alone is the sentence before)."""
    by_measure = {m: c.by_env for m in REWARD_MEASURES if (c := reward_rank_correlation(recs, m)) is not None}
    if not any(m is not AUC and by_env for m, by_env in by_measure.items()):
        return []
    envs = [e for e in envs_in(recs) if any(e in by_env for by_env in by_measure.values())]
    parts = []
    for e in envs:
        measured = {m: by_env[e] for m, by_env in by_measure.items() if e in by_env}
        found = [m for m, c in measured.items() if m.predicts(c)]
        best = max(found, key=lambda m: m.sign * measured[m].rho) if found else None
        # a ρ that prints as the best's is not beaten by it: such measures are named as tied, not as beside it
        printed = {m: round(m.sign * measured[m].rho, 2) for m in found}
        tied = [m for m in found if m is not best and printed[m] == printed[best]]
        each = ", ".join(f"{m.label} {correlation_text(c)}" for m, c in measured.items()
                         if m is not best and m not in tied)
        if best:
            parts.append(f"{e} **{best.label}** {correlation_text(measured[best])}"
                         + "".join(f", tied with **{m.label}** {correlation_text(measured[m])}" for m in tied)
                         + (f", beside {each}" if each else ""))
        elif all(c.ci95 is None for c in measured.values()):
            parts.append(f"{e} undecided (no seed-resampled interval yet): {each}")
        else:
            parts.append(f"{e} none: {each}")
    return ["Which measure of a reward, computed without RL, predicts its RL score within each env (ρ's "
            "seed-resampled interval wholly above 0, below 0 for the EPIC distance): " + "; ".join(parts) + "."]


def _learned_reward_scores(recs: list[RunRecord]) -> list[tuple[RunRecord, float]]:
    """The scored runs on a learned reward (controls and policy learners left out), on envs with reference rows,
    each with its normalised score."""
    ends, _ = stats.reference_scores(recs)
    return [(r, stats.normalise(r.score, ends[r.env])) for r in recs if r.eval is not None and r.env in ends
            and (i := method_info(r.method)) is not None and i.learns_reward and i.control is None]


def _failures_only(recs: list[RunRecord], envs: list[str]) -> str:
    """The clause naming those of `envs` where every run on a learned reward scores below `FAILED_BELOW`: a ρ
    between a measure and the score there orders failed runs by how little they earned, not good rewards from bad
    ones."""
    best: dict[str, float] = {}
    for r, score in _learned_reward_scores(recs):
        if r.env in envs:
            best[r.env] = max(best.get(r.env, score), score)
    failed = [f"{e} (best {best[e]:.2f})" for e in envs if e in best and best[e] < FAILED_BELOW]
    return (f"; on {', '.join(failed)} every learned reward scores below {FAILED_BELOW}: ρ there orders failures "
            "only" if failed else "")


def _failure_sentence(recs: list[RunRecord]) -> list[str]:
    """Where the runs on a learned reward (controls left out) that score below `FAILED_BELOW` fail: by their reward
    or by their RL (`measures.failure_lies_with`), per method × env with its number of seeds."""
    failed = [r for r, score in _learned_reward_scores(recs) if score < FAILED_BELOW]
    if not failed:
        return []
    rank = {m: i for i, m in enumerate(ordered(r.method for r in failed))}
    envs = envs_in(failed)
    by_kind: dict[str | None, list[RunRecord]] = {}
    for r in sorted(failed, key=lambda r: (rank[r.method], envs.index(r.env))):
        by_kind.setdefault(failure_lies_with(r), []).append(r)

    def runs(kind: str | None) -> str:
        n = len(by_kind[kind])
        return f"{n} run{'s' if n != 1 else ''} ({_cells(by_kind[kind])})"

    parts = []
    if "reward" in by_kind:
        parts.append(f"**by the reward** on {runs('reward')}: it ranks RL's policy at or above the expert's episodes, "
                     "so it is the reward that orders them wrongly" + _fall_clause(by_kind["reward"]))
    if "RL" in by_kind:
        parts.append(f"**by RL** on {runs('RL')}: the reward ranks the expert's episodes above RL's policy, and RL "
                     "did not get there")
    if None in by_kind:
        parts.append(f"unattributed on {runs(None)}: the record has no γ-return of the policy")
    return [f"Where the learned rewards that score below {FAILED_BELOW} normalised fail (the learned reward's own "
            "γ-return of RL's policy against the expert's): " + "; ".join(parts) + "."]


def _fall_clause(by_the_reward: list[RunRecord]) -> str:
    """Of the failures by the reward whose RL bootstrapped its falls, how many rewards pay the fall
    (`measures.pays_the_fall`), per method × env."""
    pays = [(r, p) for r in by_the_reward if (p := pays_the_fall(r)) is not None]
    level = [r for r in by_the_reward if constant_reward(r) and terminal_reward_per_step(r) is not None]
    if not pays and not level:
        return ""
    paying = [r for r, p in pays if p]
    return (f"; of the {len(pays) + len(level)} whose RL bootstrapped its falls, {len(paying)} "
            f"pay{'s' if len(paying) == 1 else ''} the fall" + (f" ({_cells(paying)})" if paying else "")
            + ": the terminal states RL fell into earn more per step, r(s_T), than its live steps, so falling is what "
            "the reward asks for" + _ladder_fall_clause(paying)
            + (f"; {len(level)} learned a constant reward ({_cells(level)}), which makes a fall worth exactly what "
               "living is: it asks for neither" if level else ""))


def _ladder_fall_clause(paying: list[RunRecord]) -> str:
    """Of the rewards that pay RL's falls, how many pay the policy ladder's falls too (`pays_the_ladder_fall`):
    those a measure over the ladder can see; the others pay falls that the ladder's episodes never reach."""
    seen = [(r, p) for r in paying if (p := pays_the_ladder_fall(r)) is not None]
    if not seen:
        return ""
    unseen = [r for r, p in seen if not p]
    both = len(seen) - len(unseen)
    return (f"; of the {len(seen)} of these whose ladder falls are measured, {both} pay{'s' if both == 1 else ''} "
            "the ladder's falls too (r(s_T) above the expert rung's live reward per step)"
            + (f", and {len(unseen)} pay{'s' if len(unseen) == 1 else ''} them less ({_cells(unseen)}): the falls "
               "RL found lie where the ladder's noisy experts never fall, so no measure over the ladder sees them"
               if unseen else ""))


def _cells(recs: list[RunRecord]) -> str:
    """"method env ×seeds" per method × env of `recs`, in their order."""
    counts = Counter((r.method, r.env) for r in recs)
    return ", ".join(f"{m} {e}" + (f" ×{n}" if n > 1 else "") for (m, e), n in counts.items())


def _control_status(recs: list[RunRecord]) -> list[str]:
    """Under `fixed`: each control against its acceptance bound on each env (`measures.control_check`: the bound is
    on the mean over seeds, a seed past it is named)."""
    ends, _ = stats.reference_scores(recs)
    out = []
    for kind, bound in (("survival", f"≤ {CONTROL_CEILING}"), ("ceiling", f"≥ {RL_FLOOR}")):
        control = next((m for m in _controls(recs) if method_info(m).control == kind), None)
        envs = [e for e in envs_in([r for r in recs if r.method == control]) if e in ends]
        if control is None or not envs:
            continue
        checks = {e: control_check(kind, [r for r in recs if r.method == control and r.env == e], ends[e])
                  for e in envs}
        failing = [f"{e} ({c.value:.2f})" for e, c in checks.items() if not c.holds]
        outside = [f"{e} seed {s} ({v:.2f})" for e, c in checks.items() if c.holds for s, v in c.outside]
        every_seed = all(c.on_every_seed for c in checks.values())
        out.append(f"`{control}` {bound} normalised (mean over seeds) on {', '.join(envs)}: "
                   + ("holds" + (", and on every seed" if every_seed else "") if not failing
                      else f"FAILS on {', '.join(failing)}")
                   + (f"; alone past the bound: {', '.join(outside)}" if outside else "") + ".")
    return out


def faithful_runs(report: Report, method: str) -> tuple[list[RunRecord], list[RunRecord]]:
    """The faithful grid runs of `method` whose reward counts (today's settings, and other RL settings only: the
    same reward) and, of those, the ones scored at today's settings."""
    today = [r for r in report.got.records if r.method == method and r.sweep is None and variant(r) == "faithful"]
    seen = {run_identity(r) for r in today}
    elsewhere = [r for r, other in report.got.other_settings if other.rl_only and r.method == method
                 and r.sweep is None and variant(r) == "faithful" and run_identity(r) not in seen]
    return [*today, *one_record_per_run(elsewhere)[0]], today


def reproduction_verdict(report: Report) -> str | None:
    """One sentence: the proposed method reproduces where its faithful reward ranks expert states above random ones
    (mean AUC of r̃ over its seeds above chance) on every env it was learned on, and its `paper`-budget Table 1
    score reaches `REPRODUCES_SHARE` of the paper's on every env with such a run (under the paper's protocol)."""
    method = proposed_method()
    if method is None:
        return None
    rewards, scored = faithful_runs(report, method)
    if not rewards:
        return None
    aucs = {e: mean_of([r.diagnostics.auc_reward_expert_vs_random for r in rewards if r.env == e])
            for e in envs_in(rewards)}
    aucs = {e: a for e, a in aucs.items() if a is not None}
    inverted = [e for e, a in aucs.items() if a <= CHANCE]
    row = paper_row(method)
    cells = []
    for e in envs_in(scored):
        runs = [r for r in scored if r.env == e and r.budget == "paper" and r.protocol == "paper"]
        paper = SPECS[e].paper_scores if e in SPECS else {}
        if runs and row in paper:
            mean, random = float(np.mean([r.score for r in runs])), paper.get("Random", 0.0)
            share = (mean - random) / (paper[row] - random) if paper[row] > random else None
            cells.append((e, mean, paper[row], share, len(runs)))
    short = [c for c in cells if c[3] is None or c[3] < REPRODUCES_SHARE]
    auc_text = ", ".join(f"{e} {a:.2f}" for e, a in aucs.items())
    score_text = "; ".join(f"{e} {m:.2f} against the paper's {p:.2f} (n={n})" for e, m, p, _, n in cells)
    reproduces = not inverted and not short and bool(cells)
    verdict = ("**Yes**" if reproduces else "**No**" if inverted or short else "**Not yet decided**")
    because = [f"mean AUC of its faithful reward r̃ (held-out expert vs random states): {auc_text}"
               + (f" — at or below chance on {', '.join(inverted)}" if inverted else "")]
    because.append(f"`paper`-budget Table 1 score: {score_text}" if cells
                   else "no `paper`-budget run scored at today's settings")
    rule = (f"(the rule: r̃'s AUC above {CHANCE} on every env and, on every env with a `paper`-budget run, a score "
            f"of at least {REPRODUCES_SHARE:.0%} of the paper's above its Random row)")
    return f"{verdict}: " + "; ".join(because) + f" {rule}."
