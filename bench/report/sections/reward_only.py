"""Reward-only runs (`bench run --stages reward`): ablations of a learned reward, no RL, no score."""

from __future__ import annotations

import numpy as np

from bench.report.fmt import (
    fmt,
)
from bench.report.measures import (
    config_changes,
)
from bench.report.records import Report
from bench.run.record import Diagnostics, RunRecord


def render(report: Report) -> list[str]:
    lines = reward_only_section(report.got.reward_only)
    if not lines:
        return []
    return ["## Reward-only runs", "", lines[0], "", "<details><summary>Every reward-only run</summary>", "",
            *lines[2:], "", "</details>", ""]


def _top_lift_std_ratios(d: Diagnostics, k: int = 2) -> str:
    """The generator's fake-std ÷ expert-std in the k state dimensions where f's lift is largest: below 1 the
    fakes are under-dispersed exactly where f decides (the mechanism of an inverted reward)."""
    lifts, ratios = d.f_lift_by_dim, d.metric("fake_std_over_expert_std_stage1")  # SOLO-IRL's own metric
    if not lifts or not ratios:
        return "–"
    top = np.argsort(-np.abs(np.asarray(lifts, dtype=float)))[:k]
    return ", ".join(f"dim {i}: {ratios[i]:.2f}" if ratios[i] is not None else f"dim {i}: –" for i in top)


def reward_only_section(records: list[RunRecord]) -> list[str]:
    """Reward-only runs (ablations of a learned reward), one row each: what the run changed, AUC of f and r̃
    (held-out expert vs random states), and the fakes' dispersion where f decides."""
    if not records:
        return []
    lines = ["Reward learning and its diagnostics only (`bench run --stages reward`): no RL, no score, never in "
             "Table 1. AUC 0.5 = chance, < 0.5 = inverted (random states scored above the expert's).", "",
             "| method | env | budget | protocol | seed | config changed | AUC f | AUC r̃ | fake std ÷ expert std "
             "(top-lift dims of f) |", "|---|---|---|---|---|---|---|---|---|"]
    for r in sorted(records, key=lambda r: (r.method, r.env, r.budget, config_changes(r), r.seed)):
        d = r.diagnostics
        lines.append(f"| {r.method} | {r.env} | {r.budget} | {r.protocol} | {r.seed} | "
                     f"{config_changes(r)} | {fmt(d.auc_f_expert_vs_random)} | "
                     f"{'– (stage 1 only)' if r.stage1_only else fmt(d.auc_reward_expert_vs_random)} | "
                     f"{_top_lift_std_ratios(d)} |")
    return lines
