"""Statistics for the report: normalised scores and rliable aggregates (mean, IQM) with 95% stratified-bootstrap
confidence intervals, and performance profiles. Pure functions over one layout: method → (runs × envs)."""

from __future__ import annotations

import warnings
import zlib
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
class Correlation:
    """Spearman's ρ over runs, with a 95% percentile interval from resampling seeds (all runs of a resampled seed
    together: runs of one seed share its RNG stream and, within an env, its expert and demonstrations, so runs are
    not independent, seeds are). None where one seed gives nothing to resample or too few resamples have a ρ."""

    rho: float
    runs: int
    seeds: int
    ci95: tuple[float, float] | None

    @property
    def ranks(self) -> bool:
        """`RANKS_RULE`: the interval's lower end is above 0."""
        return self.ci95 is not None and self.ci95[0] > 0


RANKS_RULE = ("a protocol ranks rewards on an env where Spearman's ρ between the reward's measure and the runs' "
              "normalised scores has a seed-resampled 95% interval entirely above 0")
"""The one rule by which the report says a protocol ranks rewards (`Correlation.ranks`)."""


@dataclass(frozen=True)
class RankCorrelation:
    """ρ between runs' reward AUCs and their normalised scores: pooled over every env, and within each env (where
    pooling could make a ρ of env difficulty: envs whose rewards rank well and whose RL scores well line up even
    when neither follows the other inside any env)."""

    pooled: Correlation
    by_env: dict[str, Correlation]  # the envs with at least 3 runs and a spread


def _spearman(auc: np.ndarray, score: np.ndarray) -> float | None:
    if len(auc) < 3 or np.ptp(auc) == 0 or np.ptp(score) == 0:
        return None  # nothing to rank by: no ρ, not ρ = nan
    return float(_spearman_rows(auc[None], score[None])[0])


def _spearman_rows(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Spearman's ρ of each row pair (average ranks for ties, as scipy's); nan where a row has no spread."""
    from scipy.stats import rankdata

    ra, rb = (rankdata(x, axis=1) for x in (a, b))
    ra, rb = ra - ra.mean(axis=1, keepdims=True), rb - rb.mean(axis=1, keepdims=True)
    with np.errstate(invalid="ignore", divide="ignore"):
        return (ra * rb).sum(axis=1) / np.sqrt((ra**2).sum(axis=1) * (rb**2).sum(axis=1))


def seed_resampled(measure: np.ndarray, score: np.ndarray, seeds: np.ndarray, resamples: int = 2000,
                   seed: int = 0) -> Correlation | None:
    """Spearman's ρ of (measure, score) over runs and its interval from resampling seeds with replacement (a
    cluster bootstrap: a resampled seed brings all of its runs). Deterministic (`seed`)."""
    rho = _spearman(measure, score)
    if rho is None:
        return None
    distinct = np.unique(seeds)
    if len(distinct) < 2:
        return Correlation(rho, len(measure), 1, None)
    rows = [np.flatnonzero(seeds == s) for s in distinct]
    picks = np.random.default_rng(seed).integers(len(distinct), size=(resamples, len(distinct)))
    boot = []
    # resamples of one size at once (seeds can hold different numbers of runs)
    sizes = np.array([sum(len(rows[k]) for k in pick) for pick in picks])
    for size in np.unique(sizes):
        idx = np.array([np.concatenate([rows[k] for k in pick]) for pick in picks[sizes == size]])
        values = _spearman_rows(measure[idx], score[idx]) if size >= 3 else np.array([])
        boot.extend(values[np.isfinite(values)])
    ci = (tuple(float(q) for q in np.percentile(boot, [2.5, 97.5])) if len(boot) >= 0.95 * resamples else None)
    return Correlation(rho, len(measure), len(distinct), ci)


def auc_score_rank_correlation(records: list[RunRecord], resamples: int = 2000,
                               measure: str = "auc_reward_expert_vs_random") -> RankCorrelation | None:
    """ρ over runs between a measure of the learned reward computed without RL (by default its AUC, held-out
    expert vs random states; `ladder_tau` its order of the policy ladder) and the run's normalised score, pooled and
    per env, with seed-resampled intervals (`seed_resampled`); None with fewer than 3 runs or no spread. A protocol
    that ranks rewards shows ρ clearly above 0: a reward that ranks expert states higher makes RL score higher."""
    ends, _ = reference_scores(records)
    runs = [(r.env, r.seed, value, normalise(r.score, ends[r.env])) for r in records
            if r.env in ends and (value := getattr(r.diagnostics, measure)) is not None]
    envs = np.array([e for e, *_ in runs])
    seeds = np.array([s for _, s, *_ in runs])
    auc, score = (np.array([p[i] for p in runs], dtype=float) for i in (2, 3))
    pooled = seed_resampled(auc, score, seeds, resamples)
    if pooled is None:
        return None
    by_env = {str(e): c for e in sorted(set(envs))
              if (c := seed_resampled(auc[envs == e], score[envs == e], seeds[envs == e], resamples)) is not None}
    return RankCorrelation(pooled, by_env)


def stratified_resamples(x: np.ndarray, reps: int, seed: int) -> np.ndarray:
    """rliable's stratified bootstrap over runs, vectorised: for each of `reps` resamples, each task's (column's)
    runs drawn with replacement from that task's runs. x: (runs × tasks) → (reps × runs × tasks).

    rliable draws the same resamples one at a time through arch (2000 Python-level calls per method, per
    aggregate, per τ of a profile: 100 s of the report's 170 s); this draws them at once."""
    rng = np.random.default_rng(seed)
    runs, tasks = x.shape
    idx = rng.integers(runs, size=(reps, runs, tasks))
    return np.take_along_axis(np.broadcast_to(x, (reps, runs, tasks)), idx, axis=1)


def _iqm(samples: np.ndarray) -> np.ndarray:
    """Interquartile mean of each resample's scores (rliable's `aggregate_iqm`: scipy's 25% trimmed mean)."""
    from scipy.stats import trim_mean

    return trim_mean(samples.reshape(len(samples), -1), 0.25, axis=1)


def _percentile_ci(boot: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    return np.percentile(boot, 2.5, axis=0), np.percentile(boot, 97.5, axis=0)


def method_seed(method: str, seed: int) -> int:
    """A method's own resampling seed, from its name: its interval is then the same in every table and sentence
    that bootstraps the same scores, whichever other methods share the call (an index in the call's method list
    gave Findings and the normalised-scores table different intervals for one method's one set of scores)."""
    return seed + zlib.crc32(method.encode())


def aggregates(scores: dict[str, np.ndarray], reps: int = 2000, seed: int = 0) -> dict[str, dict[str, tuple]]:
    """Mean and IQM of normalised scores with 95% stratified-bootstrap percentile CIs (rliable's point estimates
    and interval definition; resamples drawn by `stratified_resamples`, seeded)."""
    from rliable import metrics

    out = {}
    for m, x in sorted(scores.items()):
        boot = stratified_resamples(x, reps, method_seed(m, seed))
        means = boot.mean(axis=(1, 2))
        iqms = _iqm(boot)
        out[m] = {"mean": (float(metrics.aggregate_mean(x)), *map(float, _percentile_ci(means))),
                  "iqm": (float(metrics.aggregate_iqm(x)), *map(float, _percentile_ci(iqms)))}
    return out


def mean_over_seeds(method: str, seeds: dict[int, float]) -> np.ndarray:
    """One method's mean of one cell's per-seed scores and its 95% interval (`aggregates` of one env): (point, low,
    high)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", FutureWarning)  # arch, inside rliable: its random_state deprecation
        return np.array(aggregates({method: np.array(list(seeds.values()))[:, None]})[method]["mean"])


def performance_profiles(scores: dict[str, np.ndarray], taus: np.ndarray, reps: int = 2000, seed: int = 0
                         ) -> tuple[dict[str, np.ndarray], dict[str, np.ndarray]]:
    """Fraction of runs (over seeds and envs) with normalised score > τ, per method (rliable's score
    distribution), and its 95% stratified-bootstrap band: (2 × len(taus)) per method."""
    from rliable import library as rly

    profiles, bands = {}, {}
    for m, x in sorted(scores.items()):
        profiles[m] = rly.score_distributions(x, taus)
        boot = stratified_resamples(x, reps, method_seed(m, seed)).reshape(reps, -1)
        fractions = (boot[:, :, None] > taus[None, None, :]).mean(axis=1)
        bands[m] = np.stack(_percentile_ci(fractions))
    return profiles, bands
