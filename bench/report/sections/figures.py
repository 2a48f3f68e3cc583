"""The figures of a budget × protocol: Figs. 3–7 of the paper, dimension lifts, RL curves of every reward."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from bench.core.envs import get_spec
from bench.report.fmt import (
    img,
)
from bench.report.palette import style
from bench.report.records import (
    Part,
    Report,
    envs_in,
    first_run,
    method_info,
    methods_where,
    run_curves,
)
from bench.run.record import RunRecord


def _lift_rows(recs: list[RunRecord], env: str) -> list[dict]:
    """Per reward method (and f where logged) and state dimension: the lift of `lift_by_dimension` in units of
    the score's std over held-out expert and random transitions, averaged over the seeds that logged it."""
    rows = []
    for m in methods_where(lambda i: i.diagnosed):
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


def render(report: Report, part: Part) -> list[str]:
    figs = figures_section(report.runs(part), part, report.results, report.figures)
    return ["### Figures", "", *[f"{f}\n" for f in figs]] if figs else []


def figures_section(recs: list[RunRecord], part: Part, results: Path, figures: Path) -> list[str]:
    import pandas as pd

    from bench.core.demos import load as load_demos
    from bench.report import plots

    budget = part.key
    out: list[str] = []
    for env in envs_in(recs):
        where = f"{env} ({part.budget}, {part.protocol})"
        spec = get_spec(env).under(part.protocol)
        irl = [r for r in (first_run(recs, m, env) for m in methods_where(lambda i: i.kind == "lmdp")) if r]
        for r in (r for r in irl if method_info(r.method).generators):  # Figs. 6-7: the methods with generators
            if curves := run_curves(r):
                # the paper's method keeps the file name its figures always had
                suffix = "" if method_info(r.method).paper_row else f"-{r.method}"
                p = plots.training_dynamics(curves, f"{r.method}, {where}, seed {r.seed}",
                                            figures / f"dynamics-{budget}-{env}{suffix}.png")
                out.append(img(p, figures, f"Figs 6-7: {r.method} training dynamics, {where}"))
        base_src = next((r.baseline_source for r in irl if r.baseline_source), None)
        if irl and base_src and (results / base_src).exists():
            i, j = spec.map_dims
            expert = load_demos(results / irl[0].demos.source, spec, user_supplied=False).obs[:, [i, j]]
            base = load_demos(results / base_src, spec, user_supplied=False).obs[:, [i, j]]
            p = plots.state_distribution(expert, base, spec.map_labels, f"{where}: expert vs baseline states",
                                         figures / f"states-{budget}-{env}.png")
            out.append(img(p, figures, f"Fig 3: expert and baseline states, {where}"))
        maps = {}
        for r in irl:
            path = r.dir / "reward_map.npz"
            if path.exists():
                with np.load(path, allow_pickle=False) as z:
                    maps[r.method] = {k: z[k] for k in z.files}
        if maps:
            p = plots.reward_maps(maps, spec.map_labels, f"{where}: learned reward at a start state (seed 0)",
                                  figures / f"reward-maps-{budget}-{env}.png")
            out.append(img(p, figures, f"Figs 4-5: reward maps, {where}"))
        lifts = _lift_rows(recs, env)
        if lifts:
            p = plots.dimension_lifts(pd.DataFrame(lifts), f"{where}: which dimensions make random states score high",
                                      figures / f"lifts-{budget}-{env}.png")
            out.append(img(p, figures, f"Dimension lifts, {where}"))
        rl = {m: [c for r in sorted(recs, key=lambda r: r.seed) if r.method == m and r.env == env
                  and (c := run_curves(r).get("rl_true_return"))]
              for m in methods_where(lambda i: i.diagnosed or i.control is not None)}
        rl = {m: c for m, c in rl.items() if c}
        if rl:
            p = plots.rl_curves(rl, {m: style(m) for m in rl}, f"{where}: RL on each reward, true return",
                                figures / f"rl-curves-{budget}-{env}.png")
            out.append(img(p, figures, f"RL curves, {where}"))
    return out
