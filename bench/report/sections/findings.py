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
from bench.core.protocols import protocol_of
from bench.report import stats
from bench.report.fmt import anchor, fits, mean_of, template, with_ci
from bench.report.measures import (
    CONTROL_CEILING,
    FAILED_BELOW,
    FAILURES_TITLE,
    RL_FLOOR,
    control_check,
    failed_runs,
    learned_reward_scores,
    measure_sentence,
    measure_verdicts,
    reward_rank_correlation,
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
    role_mark,
    run_identity,
    variant,
)
from bench.run.record import RunRecord

HOW_TO_READ = ("Findings", template("findings"))

REPRODUCES_SHARE = 0.9
"""The paper's method reproduces a Table 1 cell where its `paper`-budget score reaches this share of the paper's
(above the paper's Random row, so that the share is of what the method earned)."""
CHANCE = 0.5


def render(report: Report) -> list[str]:
    if not report.parts:
        return []
    headline = report.parts[0]  # the first budget's `fixed` part where it has one: what the report ranks by
    lines = ["## Findings", ""]
    scores, covered = stats.normalised(report.runs(headline))
    methods = ranked_methods(report.runs(headline))
    if methods:
        lines.append(f"- {_best_sentence({m: scores[m] for m in methods}, covered, f' under {headline.title},')}")
    if verdict := reproduction_verdict(report):
        lines.append(f"- **Does {proposed_method()} reproduce?** {verdict}")
    if ranks := _ranks_by_part(report):
        lines.append(f"- **Does the protocol rank rewards?** By ρ(reward AUC, score) within each env: {ranks}.")
    lines += ["", *ranking_table(report, headline.budget)]
    for part in report.parts:
        sentences = part_findings(report.runs(part), part, best=part != headline)
        if sentences:
            lines += [f"- **{part.title}**:", *[f"  - {sentence}" for sentence in sentences]]
    return [*lines, ""]


def ranked_methods(recs: list[RunRecord]) -> list[str]:
    """The methods a part ranks: controls and the methods that query the expert left out."""
    scores, _ = stats.normalised(recs)
    oracles = {r.method for r in recs if queries_expert(r.method)}
    return [m for m in scores if m not in _controls(recs) | oracles]


def _ranks_by_part(report: Report) -> str:
    """Per part, on how many of its envs (with an interval) the AUC ranks rewards (`stats.RANKS_RULE`)."""
    out = []
    for part in report.parts:
        rank = reward_rank_correlation(report.runs(part))
        if rank is None or not rank.by_env:
            continue
        decided = [e for e, c in rank.by_env.items() if c.ci95 is not None]
        ranked = [e for e in decided if rank.by_env[e].ranks]
        out.append(f"[`{part.budget}`, `{part.protocol}`](#{anchor(part.heading)}) on {len(ranked)} of {len(decided)} envs"
                   + (f" ({', '.join(ranked)})" if ranked else "")
                   + (f", {len(rank.by_env) - len(decided)} undecided" if len(decided) < len(rank.by_env) else ""))
    return "; ".join(out)


def ranking_table(report: Report, budget: str) -> list[str]:
    """One row per method of `budget`, ranked by IQM of normalised scores under `fixed` (methods over fewer envs
    after those over all, each IQM over its own envs), with its IQM under `paper` and its mean normalised score per
    env under `fixed`; controls and methods that query the expert marked, as they are not ranked."""
    parts = {p.protocol: p for p in report.parts if p.budget == budget}
    first = parts.get("fixed") or next(iter(parts.values()))
    per: dict[str, dict] = {}
    for protocol, part in parts.items():
        scores, covered = stats.normalised(report.runs(part))
        if not scores:
            continue
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", FutureWarning)
            agg = stats.aggregates(scores)
        per[protocol] = {"scores": scores, "covered": covered, "agg": agg, "envs": envs_in(report.runs(part))}
    if first.protocol not in per:
        return []
    head = per[first.protocol]
    widest = max(len(c) for c in head["covered"].values())
    envs = [e for e in head["envs"] if any(e in c for c in head["covered"].values())]

    def iqm(protocol: str, m: str) -> str:
        got = per.get(protocol)
        if got is None or m not in got["scores"]:
            return "–"
        n = len(got["covered"][m])
        total = max(len(c) for c in got["covered"].values())
        return with_ci(got["agg"][m]["iqm"], got["scores"][m].shape[0]) + (f" ({n} of {total} envs)" if n < total
                                                                         else "")

    recs = report.runs(first)
    controls, oracles = _controls(recs), {m for m in head["scores"] if queries_expert(m)}
    order = sorted(head["scores"], key=lambda m: (m in oracles, m in controls, len(head["covered"][m]) < widest,
                                                  -head["agg"][m]["iqm"][0], m))
    protocols = [p for p in ("fixed", "paper") if p in per]
    lines = [f"### Ranking (budget `{budget}`; IQM [95% CI]; per env, the mean normalised score under "
             f"`{first.protocol}`)", "",
             "| method | " + " | ".join(f"IQM `{p}`" for p in protocols) + " | " + " | ".join(envs) + " |",
             "|---|" + "---|" * (len(protocols) + len(envs))]
    for m in order:
        cols = dict(zip(head["covered"][m], head["scores"][m].mean(axis=0), strict=True))
        cells = [iqm(p, m) for p in protocols] + [f"{cols[e]:.2f}" if e in cols else "–" for e in envs]
        lines.append(f"| {m}{role_mark(m)} | " + " | ".join(cells) + " |")
    return [*lines, ""]


def _controls(recs: list[RunRecord]) -> set[str]:
    return {r.method for r in recs if (i := method_info(r.method)) is not None and i.control is not None}


def _interval(agg: tuple) -> str:
    point, low, high = agg
    return f"{point:.2f} [{low:.2f}, {high:.2f}]"


def part_findings(recs: list[RunRecord], part: Part, best: bool = True) -> list[str]:
    """The sentences of one budget × protocol (`best`: with its best method; the headline part's is said first)."""
    scores, covered = stats.normalised(recs)
    controls = _controls(recs)
    oracles = {r.method for r in recs if queries_expert(r.method)}
    out = []
    methods = {m: scores[m] for m in ranked_methods(recs)}
    if methods and best:
        out.append(_best_sentence(methods, covered))
    if controls:
        out.append(f"Controls, not ranked: {', '.join(ordered(controls))}.")
    if oracles:
        out.append(f"Not ranked, as they query the expert on their own states: {', '.join(ordered(oracles))}.")
    out += _ranking_sentence(recs, part)
    out += _noise_sentence(recs)
    if verdicts := measure_verdicts(recs):
        out.append(f"Which measure of a reward, computed without RL, predicts its RL score within each env "
                   f"([ρ of each](#{anchor(part.heading)})): {measure_sentence(verdicts, brief=True)}.")
    out += _failure_sentence(recs, part)
    if protocol_of(part.protocol).bounds_controls:
        out += _control_status(recs)
    return out


def _best_sentence(methods: dict[str, np.ndarray], covered: dict[str, list[str]], where: str = "") -> str:
    """The best method by IQM among those that ran on the most envs (rows over other envs are not comparable), the
    ones whose interval overlaps its interval, the ones of one seed (no interval: not separated from it either),
    and the methods left out of the comparison with the envs they lack; `where` follows "Best" (the part, where the
    sentence stands outside its part's list)."""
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
        text = (f"Best{where} by IQM of normalised scores over {envs} ({seeds} seeds), {of}: **{best}** "
                f"{_interval(agg[best]['iqm'])}")
        if with_interval:
            text += (f"; its interval overlaps {overlapping}, so these are not separated from it" if overlap
                     else "; no other method's interval overlaps it")
        if one_seed:
            points = ", ".join(f"{m} {agg[m]['iqm'][0]:.2f}" for m in one_seed)
            text += f"; {points} ran one seed: not separated (no interval)"
    else:
        text = (f"Highest IQM{where} of normalised scores over {envs}, {of}: **{best}** {agg[best]['iqm'][0]:.2f}, from "
                "one seed: no interval, so no method is separated from another")
    lacking: dict[tuple[str, ...], list[str]] = {}  # the envs of `widest` each method has no run on
    for m in ordered(set(methods) - set(compared)):
        lacking.setdefault(tuple(e for e in widest if e not in covered[m]), []).append(m)
    if not lacking:
        return text + "."
    # the methods left out with the envs each lacks; where that runs past a bullet's length, their names, then
    # their number (the ranking table shows every method's envs)
    head = "; not compared: "
    for tail in ("; ".join(f"{', '.join(ms)} (no runs on {', '.join(missing)})" for missing, ms in lacking.items()),
                 ", ".join(ordered(m for ms in lacking.values() for m in ms))):
        if fits(text + head + tail + "."):
            return text + head + tail + "."
    n = sum(map(len, lacking.values()))
    return text + f"; {n} method{'s' if n > 1 else ''} not compared (no runs on some of these envs)."


def _ranking_sentence(recs: list[RunRecord], part: Part) -> list[str]:
    rank = reward_rank_correlation(recs)
    if rank is None or not rank.by_env:
        return []
    # an env without an interval (one seed, or too few runs per seed to resample) is neither ranked nor shown not
    # to rank, so it is said apart
    undecided = [e for e, c in rank.by_env.items() if c.ci95 is None]
    decided = {e: c for e, c in rank.by_env.items() if c.ci95 is not None}
    ranked = [e for e, c in decided.items() if c.ranks]
    unranked = [e for e in decided if e not in ranked]
    if decided:
        verdict = (f"it ranks rewards on {', '.join(ranked)}" if ranked else "it ranks rewards on no env")
        verdict += f", not on {', '.join(unranked)}" if unranked and ranked else ""
        if undecided:
            verdict += f"; {_undecided(undecided)}"
    else:
        verdict = _undecided(undecided)
    return [f"By ρ(reward AUC, score) within each env ([ρ per env](#{anchor(part.heading)})), {verdict}"
            f"{_failures_only(recs, list(rank.by_env))}."]


def score_spreads(recs: list[RunRecord]) -> dict[str, tuple[float, float]]:
    """Per env, the learned rewards' normalised scores (controls and policy learners left out): the spread between
    methods (std over methods of each one's mean over seeds) and within one (the mean over methods of their std
    over seeds, each seed rerunning reward learning and RL); envs with at least two methods of two seeds each."""
    by: dict[str, dict[str, list[float]]] = {}
    for r, score in learned_reward_scores(recs):
        by.setdefault(r.env, {}).setdefault(r.method, []).append(score)
    out = {}
    for env in envs_in(recs):
        cells = [v for v in by.get(env, {}).values() if len(v) > 1]
        if len(cells) > 1:
            out[env] = (float(np.std([np.mean(v) for v in cells], ddof=1)),
                        float(np.mean([np.std(v, ddof=1) for v in cells])))
    return out


def _noise_sentence(recs: list[RunRecord]) -> list[str]:
    """Whether the score can tell learned rewards apart on each env: where one method's seed-to-seed spread is
    near the spread between methods, RL's (and reward learning's) noise leaves a rank correlation little to order."""
    spreads = score_spreads(recs)
    if not spreads:
        return []
    each = "; ".join(f"{e} {between:.2f} against {within:.2f}" for e, (between, within) in spreads.items())
    return [f"Learned rewards' scores, spread between methods against one method's spread over seeds (std): "
            f"{each}: where the two are close, seed-to-seed noise leaves ρ little to order."]


def _undecided(envs: list[str]) -> str:
    return f"undecided on {', '.join(envs)} (no seed-resampled interval yet)"


def _failures_only(recs: list[RunRecord], envs: list[str]) -> str:
    """The clause naming those of `envs` where every run on a learned reward scores below `FAILED_BELOW`: a ρ
    between a measure and the score there orders failed runs by how little they earned, not good rewards from bad
    ones."""
    best: dict[str, float] = {}
    for r, score in learned_reward_scores(recs):
        if r.env in envs:
            best[r.env] = max(best.get(r.env, score), score)
    failed = [f"{e} (best {best[e]:.2f})" for e in envs if e in best and best[e] < FAILED_BELOW]
    return (f"; on {', '.join(failed)} every learned reward scores below {FAILED_BELOW}: ρ there orders failures "
            "only" if failed else "")


def _failure_sentence(recs: list[RunRecord], part: Part) -> list[str]:
    """How many runs on a learned reward that score below `FAILED_BELOW` fail by their reward and how many by
    their RL (`measures.failed_runs`); the table per method × env is the part's own section."""
    failed = failed_runs(recs)
    if not failed:
        return []
    by = Counter(f.lies_with for f in failed)
    pays = [f.pays_fall for f in failed if f.lies_with == "reward" and f.pays_fall is not None]
    parts = []
    if by["reward"]:
        parts.append(f"**by the reward** on {_runs(by['reward'])}"
                     + (f" ({sum(pays)} of the {len(pays)} whose falls RL bootstrapped pay the fall)" if pays else ""))
    if by["RL"]:
        parts.append(f"**by RL** on {_runs(by['RL'])}")
    if by[None]:
        parts.append(f"unattributed on {_runs(by[None])}")
    return [f"Learned rewards below {FAILED_BELOW} normalised fail " + ", ".join(parts)
            + f" ([by method and env](#{anchor(part.subheading(FAILURES_TITLE))}))."]


def _runs(n: int) -> str:
    return f"{n} run{'s' if n != 1 else ''}"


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
        runs = [r for r in scored if r.env == e and r.budget == "paper" and protocol_of(r.protocol).as_published]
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
    everywhere = len(inverted) == len(aucs) > 1
    because = [f"mean AUC of its faithful reward r̃ (held-out expert vs random states): {auc_text}"
               + (f" — at or below chance on {'every env' if everywhere else ', '.join(inverted)}" if inverted
                  else "")]
    because.append(f"`paper`-budget Table 1 score: {score_text}" if cells
                   else "no `paper`-budget run scored at today's settings")
    return f"{verdict}: " + "; ".join(because) + "."
