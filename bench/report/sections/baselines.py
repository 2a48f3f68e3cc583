"""REPORT.md's "Baselines against published results": each baseline's normalised score beside the figure its users
know (the paper's Table 1, imitation's benchmark, the method's own paper; `bench/report/anchors.toml`), with what
differs, and a computed sentence naming the cells within 0.1 of their anchor and, for the others, what their seeds'
evaluation episodes show (a policy that falls, one that stands still, or a plain score)."""

from __future__ import annotations

import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from gymnasium import spec as gym_spec

from bench.core.envs import SPECS
from bench.report import stats
from bench.report.fmt import template, with_ci
from bench.report.measures import UPRIGHT_SHARE, beyond_survival, healthy_reward, upright_steps
from bench.report.records import Part, Report, env_order, ordered, paper_row, run_curves
from bench.run.record import RunRecord

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

ANCHORS_FILE = Path(__file__).resolve().parents[1] / "anchors.toml"
BASELINES = ("bc", "bc-imitation", "dagger", "dagger-imitation", "gail", "airl", "red", "iq-learn")
"""The rows read against published results: every baseline of the paper's and the field's, and the cross-checks."""
WITHIN = 0.1
"""A cell is "at its anchor" when its mean normalised score over seeds is within this of the anchor (or its range)."""
PART = Part("quick", "fixed")
"""The part the section reads: the one with every method on three seeds."""

HOW_TO_READ = ("Baselines against published results", template("baselines", budget=PART.budget,
                                                                        protocol=PART.protocol, WITHIN=WITHIN))


@dataclass(frozen=True)
class Anchor:
    method: str
    env: str
    protocol: str
    low: float
    high: float
    source: str
    setting: str

    @property
    def text(self) -> str:
        return f"{self.low:.2f}" if self.low == self.high else f"{self.low:.2f}–{self.high:.2f}"

    def distance(self, score: float) -> float:
        return max(self.low - score, score - self.high, 0.0)


def published_anchors() -> list[Anchor]:
    """anchors.toml's, then the paper's Table 1 for each method with a paper row (normalised by the paper's own
    Expert and Random rows)."""
    with ANCHORS_FILE.open("rb") as fh:
        rows = tomllib.load(fh)["anchor"]
    out = [Anchor(a["method"], a["env"], a["protocol"], a.get("low", a.get("normalised")),
                  a.get("high", a.get("normalised")), a["source"], a["setting"]) for a in rows]
    for method in BASELINES:
        if (row := paper_row(method)) is None:
            continue
        for env, spec in SPECS.items():
            scores = spec.paper_scores
            if row in scores and "Expert" in scores and "Random" in scores:
                value = stats.normalise(scores[row], (scores["Expert"], scores["Random"]))
                out.append(Anchor(method, env, "paper", value, value, f"paper Table 1 ({scores[row]:.0f})",
                                  "terminating env; the paper's demos and budget"))
    return out


def anchor_for(anchors: list[Anchor], method: str, env: str, protocol: str) -> Anchor | None:
    """The anchor of a cell: one whose protocol matches, else any (the paper's Table 1)."""
    mine = [a for a in anchors if a.method == method and a.env == env]
    return next((a for a in mine if a.protocol == protocol), mine[0] if mine else None)


@dataclass(frozen=True)
class Cell:
    method: str
    env: str
    seeds: dict[int, float]
    """Seed → normalised score."""
    interval: np.ndarray
    """Mean over seeds and its 95% interval."""
    anchor: Anchor | None

    @property
    def mean(self) -> float:
        return float(self.interval[0])

    @property
    def at_anchor(self) -> bool | None:
        return None if self.anchor is None else self.anchor.distance(self.mean) <= WITHIN


def cells(recs: list[RunRecord], anchors: list[Anchor], protocol: str) -> list[Cell]:
    means = stats.seed_means(recs)
    ends, _ = stats.reference_scores(recs)
    out = []
    for method in ordered({m for m, _ in means} & set(BASELINES)):
        for env in env_order({e for m, e in means if m == method and e in ends}):
            seeds = {s: stats.normalise(v, ends[env]) for s, v in sorted(means[(method, env)].items())}
            out.append(Cell(method, env, seeds, stats.mean_over_seeds(method, seeds),
                            anchor_for(anchors, method, env, protocol)))
    return out


def seed_account(record: RunRecord, expert_return: float) -> str:
    """What a seed's evaluation episodes show (falls, stands still, or its score alone) and, for a policy trained
    with RL (GAIL's and AIRL's generator), what its last training episodes returned: a policy that earns the
    expert's return while it trains (actions sampled) and not when evaluated (its deterministic actions), or one
    still climbing when its steps ran out."""
    account = _evaluation_account(record, expert_return)
    if training := run_curves(record).get("generator_true_return"):
        last = [v for _, v in training[-max(1, len(training) // 10):]]
        account += f"; its generator's last training episodes returned {np.mean(last):.0f} (sampled actions)"
    return account


def _evaluation_account(record: RunRecord, expert_return: float) -> str:
    horizon = gym_spec(record.env).max_episode_steps
    bonus = healthy_reward(record.env)
    if bonus is not None:
        upright = upright_steps(record)
        if upright < UPRIGHT_SHARE * horizon:
            return f"falls (upright {upright:.0f} of {horizon} steps)"
        beyond = beyond_survival(record)
        if beyond is not None and beyond < 0.1 * (expert_return - bonus * horizon):
            return f"stands still (upright {upright:.0f} steps, {beyond:.0f} beyond the healthy bonus)"
    absorbing = record.eval.absorbing_steps
    if absorbing is not None and np.sum(absorbing) > 0:
        return f"falls ({np.sum(absorbing) / np.sum(record.eval.lengths):.0%} of its steps absorbing)"
    return f"return {record.score:.1f}"


def render(report: Report) -> list[str]:
    recs = report.runs(PART) if PART in report.parts else []
    rows = cells(recs, published_anchors(), PART.protocol)
    if not rows:
        return []
    lines = ["## Baselines against published results", "",
             f"Budget `{PART.budget}`, protocol `{PART.protocol}`, up to {max(len(c.seeds) for c in rows)} seeds; "
             "normalised scores (How to read says what the anchor is).", "",
             "| method | env | ours [95% CI] | anchor | source | the source's setting |", "|---|---|---|---|---|---|"]
    for c in rows:
        a = c.anchor
        lines.append(f"| {c.method} | {c.env} | {with_ci(c.interval, len(c.seeds))} | "
                     + (f"{a.text} | {a.source} | {a.setting} |" if a else "– | no published figure | |"))
    return [*lines, "", verdict(rows, recs), ""]


def verdict(rows: list[Cell], recs: list[RunRecord]) -> str:
    at = [f"{c.method} {c.env}" for c in rows if c.at_anchor]
    away = [c for c in rows if c.at_anchor is False]
    by_run = {(r.method, r.env, r.seed): r for r in recs}
    expert = {e: np.mean([r.score for r in recs if r.method == "expert" and r.env == e]) for e in {c.env for c in away}}
    accounts = []
    for c in away:
        below = [(s, v) for s, v in c.seeds.items() if c.anchor.distance(v) > WITHIN and v < c.anchor.low]
        seeds = "; ".join(f"seed {s} {v:.2f}: {seed_account(by_run[(c.method, c.env, s)], expert[c.env])}"
                          for s, v in below)
        side = "above" if c.mean > c.anchor.high else "below"
        accounts.append(f"{c.method} {c.env} {c.mean:.2f} {side} {c.anchor.text}" + (f" ({seeds})" if seeds else ""))
    return (f"Within {WITHIN} of their anchor: " + (", ".join(at) if at else "none") + ". "
            + ("Not: " + "; ".join(accounts) + "." if accounts else "Every anchored cell is."))
