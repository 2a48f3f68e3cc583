"""Statistics for the report: normalised scores and rliable aggregates (mean, IQM) with 95% stratified-bootstrap
confidence intervals, and performance profiles. Pure functions over one layout: method → (runs × envs)."""

from __future__ import annotations

from collections import defaultdict

import numpy as np


def seed_means(records: list[dict]) -> dict[tuple[str, str], dict[int, float]]:
    """(method, env) → {seed: mean true return over that seed's evaluation episodes}."""
    out: dict[tuple[str, str], dict[int, float]] = defaultdict(dict)
    for r in records:
        out[(r["method"], r["env"])][r["seed"]] = float(r["eval"]["mean"])
    return out


def normalised(records: list[dict]) -> tuple[dict[str, np.ndarray], dict[str, list[str]]]:
    """(score − random) / (expert − random) per env and seed; expert and random are each env's mean over seeds.

    Returns method → array (seeds × envs) and method → those envs: the envs (with an expert and a random row)
    where the method ran, and the seeds it ran on all of them (a rectangle, as rliable's bootstrap needs). Rows
    of methods that cover different envs are therefore not comparable; the report says which envs each covers.
    """
    means = seed_means(records)
    envs = sorted({env for (m, env) in means if m == "expert"} & {env for (m, env) in means if m == "random"})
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
        cols = []
        for e in usable:
            expert = np.mean(list(means[("expert", e)].values()))
            random = np.mean(list(means[("random", e)].values()))
            cols.append([(means[(m, e)][s] - random) / (expert - random) for s in seeds])
        out[m], covered[m] = np.array(cols).T, usable
    return out, covered


def aggregates(scores: dict[str, np.ndarray], reps: int = 2000, seed: int = 0) -> dict[str, dict[str, tuple]]:
    """Mean and IQM of normalised scores with 95% stratified-bootstrap CIs (rliable)."""
    from rliable import library as rly
    from rliable import metrics

    def agg(x: np.ndarray) -> np.ndarray:
        return np.array([metrics.aggregate_mean(x), metrics.aggregate_iqm(x)])

    np.random.seed(seed)  # rliable resamples with numpy's global RNG; its random_state does not control that
    points, cis = rly.get_interval_estimates(scores, agg, reps=reps, random_state=np.random.RandomState(seed))
    return {m: {"mean": (points[m][0], *cis[m][:, 0]), "iqm": (points[m][1], *cis[m][:, 1])} for m in scores}


def performance_profiles(scores: dict[str, np.ndarray], taus: np.ndarray) -> dict[str, np.ndarray]:
    """Fraction of runs (over seeds and envs) with normalised score > τ, per method."""
    from rliable import library as rly

    profiles, _ = rly.create_performance_profile(scores, taus)
    return profiles
