"""What each cell of a budget × protocol cost: env steps and wall time per stage, and the section's total."""

from __future__ import annotations

from collections import defaultdict

import numpy as np

from bench.report.fmt import template
from bench.report.records import (
    Part,
    Report,
    env_order,
    main_runs,
    ordered,
    section_key,
)
from bench.run.record import RunRecord

HOW_TO_READ = ("Cost", template("cost"))


def render(report: Report, part: Part) -> list[str]:
    section = report.runs(part)
    rows = _cost_rows(section)
    if not rows:
        return []
    fewer = [r for r in report.got.fewer_demos if section_key(r) == part.key]
    extra = ([_cost_total(fewer, "The demonstration-count runs of this section (Score against demonstrations), "
                          "besides:"), ""] if fewer else [])
    return ["### Cost", "", _cost_total(section), "", *extra,
            "<details><summary>Cost per cell (env steps, wall time)</summary>", "", rows, "", "</details>", ""]


def cost_table(records: list[RunRecord], budget: str) -> str:
    """The per-cell table of one section, then its total."""
    section = main_runs([r for r in records if section_key(r) == budget])
    rows = _cost_rows(section)
    return rows + "\n\n" + _cost_total(section) if rows else ""


def _cost_rows(section: list[RunRecord]) -> str:
    recs = [r for r in section if r.cost.reward_or_policy_learning is not None]
    by = defaultdict(list)
    for r in recs:
        by[(r.method, r.env)].append(r.cost)
    lines = ["| method | env | env steps learning reward/policy | wall s learning | env steps RL | wall s RL |",
             "|---|---|---|---|---|---|"]
    if not by:
        return ""
    for m in ordered(k[0] for k in by):
        for e in env_order({k[1] for k in by if k[0] == m}):
            costs = by[(m, e)]
            learn = [c.reward_or_policy_learning for c in costs]
            rl = [c.rl for c in costs]
            lines.append(
                f"| {m} | {e} | {np.mean([c.env_steps for c in learn]):,.0f} | "
                f"{np.mean([c.wall_s for c in learn]):.0f} | {np.mean([c.env_steps if c else 0 for c in rl]):,.0f}"
                f" | {np.mean([c.wall_s if c else 0.0 for c in rl]):.0f} |"
            )
    return "\n".join(lines)


def _cost_total(recs: list[RunRecord], lead: str = "All") -> str:
    """What the section's grid cost in all: the sum of every record's stage wall times (reference rows included),
    the figure a user needs to plan a rerun; the table above gives means per cell."""
    def hours(stage: str, rs: list[RunRecord]) -> float:
        return sum(getattr(getattr(r.cost, stage), "wall_s", 0.0) for r in rs) / 3600

    stages = ("reward_or_policy_learning", "rl", "eval")
    by_seed = defaultdict(list)
    for r in recs:
        by_seed[r.seed].append(r)
    per_seed = ", ".join(f"seed {s} {sum(hours(st, rs) for st in stages):.1f} h ({len(rs)} record{'' if len(rs) == 1 else 's'})"
                         for s, rs in sorted(by_seed.items()))
    learn, rl, ev = (hours(st, recs) for st in stages)
    return (f"{lead} {len(recs)} records of this section sum to **{learn + rl + ev:.1f} h** of wall time (learning "
            f"{learn:.1f} h, RL {rl:.1f} h, evaluation {ev:.1f} h): {per_seed}.")
