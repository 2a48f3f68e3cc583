"""RL of other lengths on a finished run's saved reward (`bench rl-length`)."""

from __future__ import annotations

from collections import defaultdict
from pathlib import Path

from bench.report.fmt import (
    fmt,
)
from bench.report.measures import (
    policy_ended,
)
from bench.report.records import Report
from bench.run.record import RunRecord


def render(report: Report) -> list[str]:
    lines = rl_length_section(report.got.on_saved_reward, report.got.records, report.results)
    return ["## RL length on a saved reward", "", *lines, ""] if lines else []


def rl_length_section(saved: list[RunRecord], records: list[RunRecord], results: Path) -> list[str]:
    """Per source run: its own RL steps and score, then each `bench rl-length` run on its saved reward (steps →
    score, its terminated share and the γ-return of the policy's episodes under the reward). A score that falls as
    RL grows longer is RL exploiting the reward better: the reward, not the budget, is then what scores low."""
    if not saved:
        return []
    by_dir = {str(r.dir.relative_to(results)): r for r in records}
    groups = defaultdict(list)
    for r in saved:
        groups[r.reward_from].append(r)
    lines = ["RL on a finished run's saved reward for other numbers of steps (`bench rl-length RUN --timesteps …`; the "
             "reward is not relearned, so only RL's length differs). Each cell: score (policy terminated share, "
             "mean length; γ-return of its episodes under the reward).", "",
             "| source run | RL steps → score |", "|---|---|"]
    for source_dir, runs in sorted(groups.items()):
        source = by_dir.get(source_dir)
        points = [(r.config.get("rl_timesteps", 0), r) for r in runs]
        if source is not None and source.cost.rl is not None:
            points.append((source.config.get("rl_timesteps") or source.cost.rl.env_steps, source))
        cells = [f"{steps:,} → {r.score:.2f} ({policy_ended([r])}; {fmt(r.diagnostics.discounted_return_policy)})"
                 + (", the run itself" if r is source else "") for steps, r in sorted(points, key=lambda p: p[0])]
        lines.append(f"| `{source_dir}` | " + "; ".join(cells) + " |")
    return lines
