"""Statistics for the report: normalised scores and rliable aggregates (mean, IQM) with 95% stratified-bootstrap
confidence intervals, and performance profiles. Pure functions over one layout: method → (runs × envs)."""

from __future__ import annotations

import warnings
from collections import defaultdict
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from bench.run.record import RunRecord


def seed_means(records: list[RunRecord]) -> dict[tuple[str, str], dict[int, float]]:
    """(method, env) → {seed: mean true return over that seed's evaluation episodes}."""
    out: dict[tuple[str, str], dict[int, float]] = defaultdict(dict)
    for r in records:
        out[(r.method, r.env)][r.seed] = r.score
    return out


def reference_scores(records: list[RunRecord]) -> tuple[dict[str, tuple[float, float]], dict[str, str]]:
    """env → (expert, random), each the env's mean over seeds of its reference row, where expert > random; and
    env → why not, for the envs where it cannot normalise (a row missing, or an expert no better than random,
    which would flip or blow up every normalised score)."""
    means = seed_means(records)
    ends: dict[str, tuple[float, float]] = {}
    unusable: dict[str, str] = {}
    for env in sorted({env for (_, env) in means}):
        if ("expert", env) not in means or ("random", env) not in means:
            unusable[env] = "no expert or no random row"
            continue
        expert = float(np.mean(list(means[("expert", env)].values())))
        random = float(np.mean(list(means[("random", env)].values())))
        if expert <= random:
            unusable[env] = f"expert {expert:.2f} ≤ random {random:.2f}"
        else:
            ends[env] = (expert, random)
    return ends, unusable


def normalise(score: float, ends: tuple[float, float]) -> float:
    """(score − random) / (expert − random): expert 1, random 0."""
    expert, random = ends
    return (score - random) / (expert - random)


def normalised(records: list[RunRecord]) -> tuple[dict[str, np.ndarray], dict[str, list[str]]]:
    """(score − random) / (expert − random) per run (a seed's mean return on one env), where expert and random
    are that env's means over their seeds (`reference_scores`; envs where expert ≤ random are left out).

    Returns method → array (seeds × envs) and method → those envs: the envs (with an expert and a random row)
    where the method ran, and the seeds it ran on all of them (a rectangle, as rliable's bootstrap needs). Rows
    of methods that cover different envs are therefore not comparable; the report says which envs each covers.
    """
    means = seed_means(records)
    ends, _ = reference_scores(records)
    envs = sorted(ends)
    methods = sorted({m for (m, _) in means} - {"expert", "random"})
    out: dict[str, np.ndarray] = {}
    covered: dict[str, list[str]] = {}
    for m in methods:
        usable = [e for e in envs if (m, e) in means]
        if not usable:
            continue
        seeds = sorted(set.intersection(*(set(means[(m, e)]) for e in usable)))
        if not seeds:
            continue
        cols = [[normalise(means[(m, e)][s], ends[e]) for s in seeds] for e in usable]
        out[m], covered[m] = np.array(cols).T, usable
    return out, covered


@dataclass(frozen=True)
class RankCorrelation:
    """Spearman's ρ between runs' reward AUCs and their normalised scores: pooled over every env, with a 95%
    percentile-bootstrap interval over runs, and within each env (where pooling could make a ρ of env
    difficulty: envs whose rewards rank well and whose RL scores well line up even when neither follows the other
    inside any env)."""

    rho: float
    runs: int
    ci95: tuple[float, float] | None  # None where too few resamples had a spread to rank by
    by_env: dict[str, tuple[float, int]]  # env → (ρ, runs), for the envs with at least 3 runs and a spread


def _spearman(auc: np.ndarray, score: np.ndarray) -> float | None:
    from scipy import stats as sps

    if len(auc) < 3 or np.ptp(auc) == 0 or np.ptp(score) == 0:
        return None  # nothing to rank by: no ρ, not ρ = nan
    return float(sps.spearmanr(auc, score).statistic)


def auc_score_rank_correlation(records: list[RunRecord], resamples: int = 2000) -> RankCorrelation | None:
    """Spearman's ρ over runs between a learned reward's AUC (held-out expert vs random states) and the run's
    normalised score; None with fewer than 3 runs or no spread. A protocol that ranks rewards shows ρ clearly
    above 0: a reward that ranks expert states higher makes RL score higher. The interval resamples runs (scipy's
    paired bootstrap, seed 0); runs of one env share its expert and demonstrations, so it is, if anything, narrow."""
    from scipy import stats as sps

    ends, _ = reference_scores(records)
    pairs = [(r.env, auc, normalise(r.score, ends[r.env])) for r in records
             if r.env in ends and (auc := r.diagnostics.auc_reward_expert_vs_random) is not None]
    envs = np.array([e for e, _, _ in pairs])
    auc, score = (np.array([p[i] for p in pairs], dtype=float) for i in (1, 2))
    rho = _spearman(auc, score)
    if rho is None:
        return None

    def statistic(a: np.ndarray, s: np.ndarray) -> float:
        value = _spearman(a, s)
        return np.nan if value is None else value

    with warnings.catch_warnings():  # scipy's own interval is nan where a resample had no ρ; ours skips those
        warnings.simplefilter("ignore", sps.DegenerateDataWarning)
        boot = sps.bootstrap((auc, score), statistic, paired=True, vectorized=False, n_resamples=resamples,
                             method="percentile", random_state=0).bootstrap_distribution
    ranked = boot[~np.isnan(boot)]  # a resample of tied runs has no ρ; at least 95% must have one
    ci = (tuple(float(q) for q in np.percentile(ranked, [2.5, 97.5]))
          if len(ranked) >= 0.95 * resamples else None)
    by_env = {str(e): (value, int(inside.sum())) for e in sorted(set(envs))
              if (value := _spearman(auc[inside := envs == e], score[inside])) is not None}
    return RankCorrelation(rho, len(pairs), ci, by_env)


def aggregates(scores: dict[str, np.ndarray], reps: int = 2000, seed: int = 0) -> dict[str, dict[str, tuple]]:
    """Mean and IQM of normalised scores with 95% stratified-bootstrap CIs (rliable)."""
    from rliable import library as rly
    from rliable import metrics

    def agg(x: np.ndarray) -> np.ndarray:
        return np.array([metrics.aggregate_mean(x), metrics.aggregate_iqm(x)])

    # rliable resamples with numpy's global RNG: its `random_state` argument changes nothing (checked: None and
    # RandomState(0) give the same CIs after one np.random.seed), so the seed goes there and nowhere else.
    np.random.seed(seed)
    points, cis = rly.get_interval_estimates(scores, agg, reps=reps)
    return {m: {"mean": (points[m][0], *cis[m][:, 0]), "iqm": (points[m][1], *cis[m][:, 1])} for m in scores}


def performance_profiles(scores: dict[str, np.ndarray], taus: np.ndarray) -> dict[str, np.ndarray]:
    """Fraction of runs (over seeds and envs) with normalised score > τ, per method."""
    from rliable import library as rly

    profiles, _ = rly.create_performance_profile(scores, taus)
    return profiles
