"""Fig. 8: the score and the reward's quality against a swept setting (`bench sweep`), beside the grid's run."""

from __future__ import annotations

from collections import defaultdict
from pathlib import Path

import numpy as np

from bench.report.fmt import (
    fmt,
    img,
    mean_of,
)
from bench.report.measures import (
    policy_ended,
    spec_noise_std,
)
from bench.report.records import (
    REFERENCE_ROWS,
    Report,
    control_method,
    main_runs,
    section_key,
)
from bench.run.record import RunRecord


def sweep_references() -> list[str]:
    """Horizontal lines of Fig. 8: the env's two ends, the survival-bias control and the RL-budget ceiling."""
    return [*REFERENCE_ROWS, *(c for c in (control_method("survival"), control_method("ceiling")) if c)]


def render(report: Report) -> list[str]:
    """Fig. 8 wherever sweep runs exist, at today's settings or at others (then said, and drawn beside the grid
    runs made at the same settings: scores at two settings never share a plot)."""
    out = sweep_section(report.got.records, report.figures)
    by_change: dict[str, list[RunRecord]] = defaultdict(list)
    for r, other in report.got.other_settings:
        by_change[other.text].append(r)
    for change, recs in sorted(by_change.items()):
        if any(r.sweep is not None for r in recs):
            # the Expert and Random rows run no RL: today's are those of every RL setting
            refs = [r for r in report.got.records if r.method in REFERENCE_ROWS]
            out += sweep_section(recs + refs, report.figures, settings=change)
    return ["## Fig. 8: noise sensitivity", "", *out] if out else []


def sweep_section(records: list[RunRecord], figures: Path, settings: str | None = None) -> list[str]:
    """Fig. 8: score against the swept value, one point per value (bars: std over seeds, or over episodes where a
    point has one seed), with the grid's own run of the method at the env spec's noise as the "paper setting"
    point, reference lines from the same env and budget, and the numbers behind the plot (score and the reward
    diagnostics, mean over seeds). `settings`: the records were made at other settings than today's, which (the
    run's → today's) it says; the reference lines then come from records at those settings too."""
    import pandas as pd

    from bench.report import plots

    sweeps = defaultdict(list)
    for r in records:
        if r.sweep is not None:
            sweeps[(r.method, r.env, section_key(r), r.sweep.param)].append(r)
    grid = main_runs(records)
    out = []
    for (method, env, budget, param), recs in sorted(sweeps.items()):
        points = [(float(r.sweep.value), "sweep", r) for r in recs]
        default = spec_noise_std(env) if param == "noise_std" else None
        if default is not None:
            points += [(default, "env spec", r) for r in grid
                       if (r.method, r.env, section_key(r)) == (method, env, budget)]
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
        same = [r for r in grid if r.env == env and section_key(r) == budget]
        refs = {m: float(np.mean(v)) for m in sweep_references()
                if (v := [r.eval.mean for r in same if r.method == m])}
        p = plots.noise_sweep(pd.DataFrame(rows).drop(columns=["runs", "scores"]), method, refs, bars,
                              f"{method} on {env} ({budget}{', other settings' if settings else ''}): score vs {param}",
                              figures / f"sweep-{method}-{env}-{budget}{'-other-settings' if settings else ''}.png")
        n_spec = sum(row["source"] == "env spec" for row in rows)
        lines = [f"{method} on {env}, budget `{budget}`: {len(recs)} sweep runs (the budget's config with only "
                 f"`{param}` changed)"
                 + (f", and the grid's run at the env spec's σ = {default:.3g} (star)" if n_spec else "")
                 + f"; bars: {bars}; dashed lines: " + ", ".join(f"{m} {v:.2f}" for m, v in refs.items())
                 + " (same env and budget)."
                 + (f" Made at other settings than the budget's today ({settings}): their scores are not Table 1's; "
                    "the star and the lines are runs at the same settings." if settings else ""),
                 "", img(p, figures, f"Fig 8: {method} on {env}, {budget}"), "",
                 "| σ | runs | seeds | score (mean ± std over seeds) | std over episodes | AUC reward | AUC f | "
                 "γ-return expert | γ-return random | γ-return policy | policy terminated (mean length) |",
                 "|---|---|---|---|---|---|---|---|---|---|---|"]
        for row in rows:
            rs, scores = row["runs"], row["scores"]
            diags = [r.diagnostics for r in rs]
            spread = f" ± {scores.std():.2f}" if len(rs) > 1 else ""
            cells = [fmt(mean_of([pick(d) for d in diags])) for pick in (
                lambda d: d.auc_reward_expert_vs_random, lambda d: d.auc_f_expert_vs_random,
                lambda d: d.discounted_return_expert, lambda d: d.discounted_return_random,
                lambda d: d.discounted_return_policy)]
            lines.append(f"| {row['noise std']:.3g} | {row['source']} | {', '.join(str(r.seed) for r in rs)} | "
                         f"{row['score']:.2f}{spread} | {row['episode std']:.2f} | "
                         + " | ".join(cells) + f" | {policy_ended(rs)} |")
        out += [*lines, ""]
    return out
