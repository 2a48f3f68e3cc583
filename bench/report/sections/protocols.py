"""Which methods change rank between the protocols: per env, each method's normalised score and its rank among
the methods under `paper` (episodes end when the agent fails) and under `fixed` (full horizon, no termination),
at one budget and at the same RL (runs at other settings never reach here), with Spearman's ρ between the two
orderings (both on the scores as printed, two decimals: methods that print alike tie). A method that climbs
under `fixed` earned its `paper` rank by something termination paid for."""

from __future__ import annotations

import numpy as np

from bench.report.fmt import template
from bench.report.records import REFERENCE_ROWS, Report, env_order, main_runs, ordered
from bench.report.stats import normalise, reference_scores, seed_means
from bench.run.record import RunRecord

PRINTED_DECIMALS = 2


def _seed_scores(records: list[RunRecord], protocol: str, env: str) -> dict[str, dict[int, float]]:
    """method → {seed: normalised score} on `env` under `protocol`, against that protocol's own expert and random
    rows (the same expert; the random policy's return depends on the protocol)."""
    recs = [r for r in records if r.protocol == protocol and r.env == env]
    ends, _ = reference_scores(recs)
    if env not in ends:
        return {}
    return {m: {seed: normalise(score, ends[env]) for seed, score in by_seed.items()}
            for (m, _), by_seed in seed_means(recs).items() if m not in REFERENCE_ROWS}


def _paired(paper: dict[str, dict[int, float]], fixed: dict[str, dict[int, float]]
            ) -> tuple[dict[str, float], dict[str, float], dict[str, list[int]]]:
    """Each method's mean over the seeds it ran under both protocols (a method with none is left out): a seed run
    under one protocol alone would compare seed-to-seed spread, not the protocols."""
    seeds = {m: sorted(paper[m].keys() & fixed[m].keys()) for m in paper.keys() & fixed.keys()}
    seeds = {m: s for m, s in seeds.items() if s}

    def mean(by_seed: dict[str, dict[int, float]], m: str) -> float:
        return float(np.mean([by_seed[m][s] for s in seeds[m]]))

    return {m: mean(paper, m) for m in seeds}, {m: mean(fixed, m) for m in seeds}, seeds


def _as_printed(scores: dict[str, float]) -> dict[str, float]:
    """Scores rounded as the table prints them, so ranks and ρ order what the reader sees: methods 0.001 of the
    expert–random gap apart (several rewards at random's level, say) tie rather than rank by noise."""
    return {m: round(s, PRINTED_DECIMALS) + 0.0 for m, s in scores.items()}  # + 0.0: no "-0.00"


def _ranks(scores: dict[str, float]) -> dict[str, int]:
    """1 = best; ties share the better rank."""
    return {m: 1 + sum(other > s for other in scores.values()) for m, s in scores.items()}


HOW_TO_READ = ("Ranks under `paper` and `fixed`", template("protocols"))


def render(report: Report) -> list[str]:
    out = []
    for budget in report.budgets:
        if comparison := protocol_comparison(report.got.records, budget):
            out += [f"## Budget `{budget}`: ranks under `paper` and `fixed`", "", *comparison]
    return out


def protocol_comparison(records: list[RunRecord], budget: str) -> list[str]:
    """The section's lines for `budget` (empty unless some env has three methods under both protocols)."""
    from scipy import stats as sps

    recs = main_runs([r for r in records if r.budget == budget])
    lines = []
    for env in env_order({r.env for r in recs}):
        paper, fixed, seeds = _paired(*(_seed_scores(recs, p, env) for p in ("paper", "fixed")))
        paper, fixed = _as_printed(paper), _as_printed(fixed)
        both = ordered(seeds)
        if len(both) < 3:
            continue
        rank_paper, rank_fixed = _ranks(paper), _ranks(fixed)
        rho = sps.spearmanr([paper[m] for m in both], [fixed[m] for m in both]).statistic
        lines += [f"{env}, {len(both)} methods under both protocols: Spearman's ρ between the two orderings "
                  f"{'–' if np.isnan(rho) else f'{rho:.2f}'}.", "",
                  "| method | seeds under both | `paper`: normalised (rank) | `fixed`: normalised (rank) | "
                  "rank change |",
                  "|---|---|---|---|---|"]
        for m in sorted(both, key=lambda m: (rank_fixed[m], rank_paper[m])):
            change = rank_paper[m] - rank_fixed[m]
            moved = "–" if change == 0 else (f"up {change}" if change > 0 else f"down {-change}")
            lines.append(f"| {m} | {', '.join(map(str, seeds[m]))} | {paper[m]:.{PRINTED_DECIMALS}f} "
                         f"({rank_paper[m]}) | {fixed[m]:.{PRINTED_DECIMALS}f} ({rank_fixed[m]}) | {moved} |")
        lines.append("")
    return lines
