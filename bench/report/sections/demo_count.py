"""REPORT.md's "Score against demonstrations": how each method's normalised score falls as it is given fewer of the
demonstration episodes (`bench run --demos-n N`, the first N of the grid's), beside the grid's own N; a figure per env,
a table of the same numbers, and a computed sentence per env: the smallest N at which each method reaches
`REACHES` and where the methods' order changes."""

from __future__ import annotations

from collections import defaultdict

import numpy as np
import pandas as pd

from bench.report import stats
from bench.report.fmt import img, template, with_ci
from bench.report.palette import style
from bench.report.records import Part, Report, env_order, ordered
from bench.report.settings import settings_changes
from bench.run.record import RunRecord

REACHES = 0.9
"""The normalised score the sentence asks each method to reach (mean over seeds)."""

HOW_TO_READ = ("Score against demonstrations", template("demo_count"))


def render(report: Report) -> list[str]:
    lines = []
    for part in report.parts:
        fewer = [r for r in report.got.fewer_demos if r.budget == part.budget and r.protocol == part.protocol
                 and not settings_changes(r)]
        if fewer:
            lines += part_section(report, part, fewer)
    return ["## Score against demonstrations", "", *lines] if lines else []


def points(grid: list[RunRecord], fewer: list[RunRecord]) -> dict[str, dict[tuple[str, int], dict[int, float]]]:
    """env → (method, N) → seed → normalised score, for the methods with runs at fewer demonstrations (their grid
    runs at the grid's N beside them)."""
    ends, _ = stats.reference_scores(grid)
    methods = {(r.method, r.env) for r in fewer}
    out: dict[str, dict] = defaultdict(lambda: defaultdict(dict))
    for r in [*fewer, *(r for r in grid if (r.method, r.env) in methods)]:
        if r.env in ends:
            out[r.env][(r.method, r.demos.episodes)][r.seed] = stats.normalise(r.score, ends[r.env])
    return out


def part_section(report: Report, part: Part, fewer: list[RunRecord]) -> list[str]:
    from bench.report import plots

    by_env = points(report.runs(part), fewer)
    lines = [f"### {part.title}", ""]
    for env in env_order(set(by_env)):
        cells = by_env[env]
        methods = ordered({m for m, _ in cells})
        ns = sorted({n for _, n in cells})
        means = {k: stats.mean_over_seeds(k[0], v) for k, v in cells.items()}
        lines += [f"| {env}: method | " + " | ".join(f"N = {n}" for n in ns) + " |", "|---|" + "---|" * len(ns)]
        for m in methods:
            lines.append(f"| {m} | " + " | ".join(with_ci(means[(m, n)], len(cells[(m, n)])) if (m, n) in cells
                                                  else "–" for n in ns) + " |")
        frame = pd.DataFrame([{"method": m, "n": n, "mean": v[0], "low": v[1], "high": v[2]}
                              for (m, n), v in means.items()])
        path = plots.demo_count_curves(frame, {m: style(m) for m in methods}, f"{env}, {part.title}",
                                       report.figures / f"demos-{part.key}-{env}.png")
        lines += ["", sentence(env, {k: float(v[0]) for k, v in means.items()}, methods, ns), "",
                  img(path, report.figures, f"Score against demonstrations, {env}, {part.title}"), ""]
    return lines


def sentence(env: str, means: dict[tuple[str, int], float], methods: list[str], ns: list[int]) -> str:
    """The smallest N at which each method's mean reaches `REACHES`, and the N at which the methods' order (by mean,
    among those run at both N) changes from the N before."""
    reach = []
    for m in methods:
        first = next((n for n in ns if means.get((m, n), -np.inf) >= REACHES), None)
        reach.append(f"{m} at N = {first}" if first is not None else f"{m} at no N up to {ns[-1]}")
    changes = []
    for before, after in zip(ns, ns[1:], strict=False):
        both = [m for m in methods if (m, before) in means and (m, after) in means]
        order = [sorted(both, key=lambda m, n=n: -means[(m, n)]) for n in (before, after)]
        if order[0] != order[1]:
            changes.append(f"from N = {before} ({' > '.join(order[0])}) to N = {after} ({' > '.join(order[1])})")
    return (f"{env}: reaches {REACHES} (mean over seeds) " + ", ".join(reach) + ". "
            + ("The methods' order changes " + "; ".join(changes) + "." if changes
               else "The methods' order is the same at every N."))
