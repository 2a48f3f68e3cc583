"""Normalised scores with rliable aggregates, whether the protocol ranks rewards, and the performance profile."""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np

from bench.report import stats
from bench.report.fmt import (
    img,
    template,
    with_ci,
)
from bench.report.measures import (
    REWARD_MEASURES,
    correlation_text,
    measure_sentence,
    measure_verdicts,
    reward_rank_correlation,
)
from bench.report.palette import style
from bench.report.records import (
    Part,
    Report,
    ordered,
    role_mark,
)
from bench.report.stats import RANKS_RULE
from bench.run.record import RunRecord

HOW_TO_READ = ("Normalised scores", template("normalised", RANKS_RULE=RANKS_RULE))


def render(report: Report, part: Part) -> list[str]:
    lines = normalised_section(report.runs(part), part, report.figures)
    return ["### Normalised scores", "", *lines, ""] if lines else []


def normalised_section(recs: list[RunRecord], part: Part, figures: Path) -> list[str]:
    from bench.report import plots

    scores, covered = stats.normalised(recs)
    _, unusable = stats.reference_scores(recs)
    left_out = [f"{e} – ({why})" for e, why in unusable.items() if any(r.env == e for r in recs)]
    if not scores:
        return [f"Normalised scores: – for {'; '.join(left_out)}."] if left_out else []
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", FutureWarning)  # arch, inside rliable: its random_state deprecation
        agg = stats.aggregates(scores)
    lines = ([f"Left out, where expert ≤ random makes a normalised score meaningless: {'; '.join(left_out)}.", ""]
             if left_out else [])
    lines += ["| method | envs | seeds × envs | mean [95% CI] | IQM [95% CI] |", "|---|---|---|---|---|"]
    for m in ordered(scores):
        seeds = scores[m].shape[0]
        mean, iqm = (with_ci(agg[m][k], seeds) for k in ("mean", "iqm"))
        lines.append(f"| {m}{role_mark(m)} | {', '.join(covered[m])} | {seeds} × {scores[m].shape[1]} | {mean} | {iqm} |")
    rank = reward_rank_correlation(recs)
    if rank is not None:
        ranked = [e for e, c in rank.by_env.items() if c.ranks]
        within = "; ".join(f"{env} {correlation_text(c)}" for env, c in rank.by_env.items())
        lines += ["", f"Does this protocol rank rewards? ρ(AUC, normalised score), pooled: {correlation_text(rank.pooled)}"
                      + (f"; within each env: {within}" if within else "") + ". By the rule in How to read it ranks "
                      + (f"rewards on {', '.join(ranked)}" if ranked else "rewards on no env") + "."]
    for measure in REWARD_MEASURES[1:]:  # the AUC's is the sentence above
        if (other := reward_rank_correlation(recs, measure)) is not None:
            within = "; ".join(f"{env} {correlation_text(c)}" for env, c in other.by_env.items())
            lines += ["", f"Which measure predicts the score: ρ({measure.label}, normalised score), pooled: "
                          f"{correlation_text(other.pooled)}" + (f"; within each env: {within}" if within else "") + "."]
    if verdicts := measure_verdicts(recs):
        lines += ["", "Which measure of a reward, computed without RL, predicts its RL score within each env (ρ's "
                      "seed-resampled interval wholly above 0, below 0 for the EPIC distance): "
                      f"{measure_sentence(verdicts)}."]
    taus = np.linspace(-0.25, 1.25, 61)
    profiles, bands = stats.performance_profiles(scores, taus)
    path = plots.performance_profile(taus, profiles, bands, {m: style(m) for m in profiles},
                                     f"Performance profile, {part.title}", figures / f"profile-{part.key}.png")
    return [*lines, "", img(path, figures, f"Performance profile, {part.title}")]
