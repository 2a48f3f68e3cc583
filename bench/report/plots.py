"""The report's figures (seaborn), each a function from plain data to a PNG. Figure numbers are the paper's."""

from __future__ import annotations

import contextvars
import functools
import hashlib
import pickle
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402
import seaborn as sns  # noqa: E402

from bench.core.store import atomic_write  # noqa: E402

sns.set_theme(style="whitegrid", context="paper")


INPUTS_KEY = "irl-bench-inputs"
"""The PNG text chunk that holds the hash of what a figure was drawn from (`drawn_once`)."""
_inputs: contextvars.ContextVar[str | None] = contextvars.ContextVar("inputs", default=None)


@functools.cache
def _code_hash() -> bytes:
    """This module's and the palette's source and the plotting libraries' versions: what else decides the pixels."""
    from bench.report import palette

    parts = [Path(__file__).read_bytes(), Path(palette.__file__).read_bytes(),
             f"{matplotlib.__version__} {sns.__version__} {np.__version__} {pd.__version__}".encode()]
    return hashlib.sha256(b"".join(parts)).digest()


def _drawn_from(path: Path) -> str | None:
    from PIL import Image

    try:
        with Image.open(path) as png:
            return png.info.get(INPUTS_KEY)
    except (OSError, ValueError):
        return None


def drawn_once(draw):
    """Draw the figure unless the PNG at its `path` was drawn from the same inputs by the same plotting code and
    library versions (their hash, in the PNG's text). Figures are deterministic, so that PNG is already the one this
    call would draw; a report regenerated after a few runs finish redraws only their figures (drawing is most of a
    report's time). Delete a figure to have it drawn again."""
    @functools.wraps(draw)
    def wrapper(*args, **kwargs):
        path = Path(kwargs["path"] if "path" in kwargs else args[-1])
        what = (args if "path" in kwargs else args[:-1], sorted((k, v) for k, v in kwargs.items() if k != "path"))
        # where the figure goes is not what it shows: the same inputs give the same bytes in any directory
        key = hashlib.sha256(pickle.dumps((draw.__name__, *what), protocol=4) + _code_hash()).hexdigest()
        if path.exists() and _drawn_from(path) == key:
            return path
        token = _inputs.set(key)
        try:
            return draw(*args, **kwargs)
        finally:
            _inputs.reset(token)
    return wrapper


def _save(fig, path: Path) -> Path:
    """PNG with no metadata that varies (matplotlib's version string dropped; the inputs' hash, which
    `drawn_once` reads): the same data give the same bytes."""
    fig.tight_layout()
    metadata = {"Software": None, **({INPUTS_KEY: key} if (key := _inputs.get()) else {})}
    atomic_write(path, lambda tmp: fig.savefig(tmp, dpi=110, format="png", metadata=metadata))
    plt.close(fig)
    return path


PLOTTED_POINTS = 2000
"""A curve of more points is thinned to this many, evenly spaced (a figure 9 inches wide shows no more)."""


def _thinned(points: list) -> list:
    step = max(1, len(points) // PLOTTED_POINTS)
    return points[::step]


@drawn_once
def training_dynamics(curves: dict, title: str, path: Path) -> Path:
    """Figs. 6–7: D(true), D(fake) and the reconstruction loss over training, per stage."""
    curves = {k: _thinned(v) for k, v in curves.items()}
    fig, axes = plt.subplots(2, 2, figsize=(9, 6), sharex="col")
    for col, stage in enumerate(("stage1", "stage2")):
        rows = []
        for key, label in ((f"{stage}_d_true", "D(true)"), (f"{stage}_d_fake", "D(fake)")):
            rows += [{"step": s, "value": v, "series": label} for s, v in curves.get(key, [])]
        if rows:  # one series per label: nothing to aggregate, so no bootstrap interval
            sns.lineplot(pd.DataFrame(rows), x="step", y="value", hue="series", errorbar=None, ax=axes[0, col])
        axes[0, col].axhline(0.5, color="grey", lw=0.8, ls=":")
        axes[0, col].set(title=f"{title}: {stage.replace('stage', 'stage ')}", ylabel="probability of true")
        rec = curves.get(f"{stage}_rec", [])
        if rec:
            sns.lineplot(x=[s for s, _ in rec], y=[v for _, v in rec], errorbar=None, ax=axes[1, col])
        axes[1, col].set(xlabel="training step (gradient updates)", ylabel="reconstruction loss")
    return _save(fig, path)


@drawn_once
def state_distribution(expert: np.ndarray, baseline: np.ndarray, labels: tuple[str, str], title: str,
                       path: Path) -> Path:
    """Fig. 3: expert and baseline (random-policy) states on two dimensions, in the expert's and random's colours."""
    from bench.report.palette import style

    fig, ax = plt.subplots(figsize=(5, 4.2))
    ax.scatter(baseline[:, 0], baseline[:, 1], s=3, color=style("random").color, alpha=0.3,
               label="baseline (random policy)")
    ax.scatter(expert[:, 0], expert[:, 1], s=3, color=style("expert").color, alpha=0.3, label="expert")
    ax.set(xlabel=labels[0], ylabel=labels[1], title=title)
    ax.legend(loc="best", markerscale=4)
    return _save(fig, path)


@drawn_once
def reward_maps(maps: dict[str, dict], labels: tuple[str, str], title: str, path: Path) -> Path:
    """Figs. 4–5: each method's learned reward over the two dimensions at a start state, over the data's range;
    where a run recorded them (`policy_*`), a second row over the range its trained policy reaches too, with the
    policy's states drawn on it: where they leave the data's range, the reward RL followed is extrapolation."""
    policy_row = any("policy_reward" in grid for grid in maps.values())
    rows = 2 if policy_row else 1
    fig, axes = plt.subplots(rows, len(maps), figsize=(4.6 * len(maps), 4 * rows), squeeze=False)
    for col, (method, grid) in enumerate(maps.items()):
        ax = axes[0, col]
        mesh = ax.pcolormesh(grid["x"], grid["y"], grid["reward"], shading="auto", cmap="viridis")
        _reward_colorbar(fig, mesh, ax)
        _value_range(ax, grid["reward"])
        ax.set(xlabel=labels[0], ylabel=labels[1], title=f"{method}: learned reward")
        if not policy_row:
            continue
        ax = axes[1, col]
        if "policy_reward" not in grid:
            ax.set_axis_off()
            continue
        mesh = ax.pcolormesh(grid["policy_x"], grid["policy_y"], grid["policy_reward"], shading="auto",
                             cmap="viridis")
        _reward_colorbar(fig, mesh, ax)
        _value_range(ax, grid["policy_reward"])
        ax.scatter(grid["policy_states"][:, 0], grid["policy_states"][:, 1], s=2, c="white", alpha=0.5,
                   label="trained policy's states")
        ax.add_patch(plt.Rectangle((grid["x"][0], grid["y"][0]), grid["x"][-1] - grid["x"][0],
                                   grid["y"][-1] - grid["y"][0], fill=False, ec="red", lw=1, label="data's range"))
        ax.set(xlabel=labels[0], ylabel=labels[1], title=f"{method}: over its policy's range")
        ax.legend(loc="upper right", fontsize=7, markerscale=4)
    fig.suptitle(title)
    return _save(fig, path)


def _reward_colorbar(fig, mesh, ax) -> None:
    """A colourbar with plain tick labels: matplotlib's offset notation ("1e-7 − 3.477e-3") sits over the panel's
    title when a reward is nearly constant; the printed range says how narrow it is instead."""
    from matplotlib.ticker import FormatStrFormatter

    fig.colorbar(mesh, ax=ax, label="learned reward (this panel's scale)", format=FormatStrFormatter("%.4g"))


def _value_range(ax, values: np.ndarray) -> None:
    """Each panel scales its own colours: its range, printed on it, says whether a gradient is real."""
    lo, hi = float(np.nanmin(values)), float(np.nanmax(values))
    ax.text(0.02, 0.02, f"range [{lo:.4g}, {hi:.4g}]", transform=ax.transAxes, fontsize=7, color="white",
            bbox={"facecolor": "black", "alpha": 0.5, "pad": 1.5})


CURVE_POINTS = 200
"""Points of the common env-step grid the seeds' RL curves are interpolated onto."""


def seed_band(curves: list[list[tuple[int, float]]], smooth: int = 20) -> tuple[np.ndarray, ...] | None:
    """Seeds' true-return curves (each smoothed by a running mean over `smooth` episodes) on one grid of env
    steps, from the latest first step to the earliest last step of any seed: (grid, mean, min, max) over seeds.
    Computed once per method: no bootstrap per step."""
    series = []
    for points in curves:
        if len(points) < 2:
            continue
        steps, returns = np.asarray(points, dtype=float).T
        kernel = np.ones(min(smooth, len(returns)))
        smoothed = np.convolve(returns, kernel, mode="full")[: len(returns)] / np.convolve(
            np.ones_like(returns), kernel, mode="full")[: len(returns)]  # the mean of up to `smooth` episodes
        series.append((steps, smoothed))
    if not series:
        return None
    lo, hi = max(s[0] for s, _ in series), min(s[-1] for s, _ in series)
    if hi <= lo:
        return None
    grid = np.linspace(lo, hi, CURVE_POINTS)
    values = np.array([np.interp(grid, s, v) for s, v in series])
    return grid, values.mean(axis=0), values.min(axis=0), values.max(axis=0)


@drawn_once
def rl_curves(curves: dict[str, list[list[tuple[int, float]]]], styles: dict, title: str, path: Path) -> Path:
    """True episode return against env steps while RL trains on each reward: per method the mean over its seeds
    (each smoothed over 20 episodes) and, with two seeds or more, the band between the lowest and highest seed."""
    fig, ax = plt.subplots(figsize=(7, 4.5))
    for method, per_seed in curves.items():
        band = seed_band(per_seed)
        if band is None:
            continue
        grid, mean, low, high = band
        st = styles[method]
        n = sum(len(c) >= 2 for c in per_seed)
        ax.plot(grid, mean, color=st.color, ls=st.linestyle, lw=1.3, label=f"{method} (n={n})")
        if n > 1:
            ax.fill_between(grid, low, high, color=st.color, alpha=0.15, lw=0)
    ax.set(title=title, xlabel="env steps of RL", ylabel="true episode return")
    ax.legend(fontsize=7, bbox_to_anchor=(1.02, 1), loc="upper left")
    return _save(fig, path)


@drawn_once
def noise_sweep(points: pd.DataFrame, method: str, refs: dict[str, float], bars: str, title: str,
                path: Path) -> Path:
    """Fig. 8: `method`'s score against noise σ (log x) with error bars `err` (what they are: `bars`); the env
    spec's σ (the grid's run) as a star; `refs` (row or method: score) as horizontal lines, each in its own colour
    (`palette.style`, the same as in every other figure)."""
    from bench.report.palette import style

    fig, ax = plt.subplots(figsize=(8.5, 4))
    ax.errorbar(points["noise std"], points["score"], yerr=points["err"], marker="o", capsize=3,
                color=style(method).color, label=f"{method} score (bars: {bars})")
    spec = points[points["source"] == "env spec"]
    if len(spec):
        ax.scatter(spec["noise std"], spec["score"], marker="*", s=160, color="black", zorder=3,
                   label="grid run at the env spec's σ")
    # The y range fits the points and every reference line near them; a line far above (the expert's 5000 on
    # Walker2d against scores of a few hundred) would flatten the curve, so it is named in the legend instead.
    top = float((points["score"] + points["err"]).max())
    lo = min([float((points["score"] - points["err"]).min()), *refs.values()])
    hi = max([top, *[v for v in refs.values() if v <= 4 * max(top, 0) + 1]])
    pad = 0.08 * (hi - lo) + 1e-9
    for name, value in refs.items():
        off = value > hi + pad
        ax.axhline(value, ls="--", lw=1, color=style(name).color,
                   label=f"{name} {value:.0f} (above the plot)" if off else name)
    ax.set_ylim(lo - pad, hi + pad)
    ax.set(xscale="log", title=title, xlabel="noise std σ", ylabel="true return")
    ax.legend(fontsize=7, bbox_to_anchor=(1.02, 1), loc="upper left")
    return _save(fig, path)


@drawn_once
def dimension_lifts(df: pd.DataFrame, title: str, path: Path) -> Path:
    """Heatmap: per score (row) and state dimension (column), how much that dimension's random-policy values
    raise the score of held-out expert states, in units of the score's std (red: raises, blue: lowers)."""
    table = df.pivot_table(index="score", columns="dim", values="lift", sort=False)
    fig, ax = plt.subplots(figsize=(max(6.0, 0.45 * table.shape[1] + 2.5), 0.45 * table.shape[0] + 1.6))
    bound = max(float(np.nanmax(np.abs(table.to_numpy()))), 1e-6)
    sns.heatmap(table, cmap="RdBu_r", center=0, vmin=-bound, vmax=bound, annot=table.shape[1] <= 24, fmt=".1f",
                annot_kws={"size": 6}, cbar_kws={"label": "lift (score std)"}, ax=ax)
    ax.set(xlabel="state dimension (0-based) taken from random-policy states", ylabel="", title=title)
    return _save(fig, path)


@drawn_once
def performance_profile(taus: np.ndarray, profiles: dict[str, np.ndarray], bands: dict[str, np.ndarray],
                        styles: dict, title: str, path: Path) -> Path:
    """rliable's performance profile: per method the fraction of runs above each τ and its 95% band."""
    fig, ax = plt.subplots(figsize=(7.5, 4.5))
    for method, prof in profiles.items():
        st = styles[method]
        ax.plot(taus, prof, color=st.color, ls=st.linestyle, lw=1.3, label=method)
        low, high = bands[method]
        ax.fill_between(taus, low, high, color=st.color, alpha=0.12, lw=0)
    ax.set(xlabel="normalised score τ (0: random, 1: expert)", ylabel="fraction of runs with score > τ", title=title)
    ax.legend(fontsize=7, bbox_to_anchor=(1.02, 1), loc="upper left")
    return _save(fig, path)


@drawn_once
def demo_count_curves(points: pd.DataFrame, styles: dict, title: str, path: Path) -> Path:
    """Normalised score against the number of demonstration episodes N (log x): per method (`points`: method, n,
    mean, low, high) its mean over seeds and the seed-resampled 95% interval as a band; the expert (1) and random
    (0) as reference lines."""
    fig, ax = plt.subplots(figsize=(7, 4.5))
    for method, rows in points.groupby("method", sort=False):
        rows = rows.sort_values("n")
        st = styles[method]
        ax.plot(rows["n"], rows["mean"], color=st.color, ls=st.linestyle, marker="o", ms=4, lw=1.3, label=method)
        ax.fill_between(rows["n"], rows["low"], rows["high"], color=st.color, alpha=0.15, lw=0)
    ax.axhline(1.0, color="black", lw=1, ls="--", label="expert")
    ax.axhline(0.0, color="grey", lw=1, ls="--", label="random")
    ax.set(xscale="log", title=title, xlabel="demonstration episodes N", ylabel="normalised score")
    ax.set_xticks(sorted(points["n"].unique()), [str(n) for n in sorted(points["n"].unique())])
    ax.legend(fontsize=7, bbox_to_anchor=(1.02, 1), loc="upper left")
    return _save(fig, path)
