"""Records at other settings than their budget gives today: kept, listed, never in a table beside today's."""

from __future__ import annotations

from collections import defaultdict

from bench.report.fmt import (
    cell,
)
from bench.report.records import (
    Report,
    env_order,
    ordered,
)
from bench.report.settings import OtherSettings
from bench.run.record import RunRecord


def render(report: Report) -> list[str]:
    lines = other_settings_section(report.got.other_settings)
    if not lines:
        return []
    return ["## Records at other settings", "", lines[0], "", "<details><summary>Every such record, grouped</summary>",
            "", *lines[2:], "", "</details>", ""]


def other_settings_section(other: list[tuple[RunRecord, OtherSettings]]) -> list[str]:
    """The records made at other shared settings, by budget, protocol, env, how they differ and method."""
    if not other:
        return []
    by: dict[tuple, list[RunRecord]] = defaultdict(list)
    for rec, change in other:  # a sweep point is its own row: never averaged with the grid's runs
        method = rec.method if rec.sweep is None else f"{rec.method} (sweep {rec.sweep.param}={rec.sweep.value})"
        by[(rec.budget, rec.protocol, rec.env, change.text, method)].append(rec)
    lines = ["Finished runs whose expert, RL or method settings are not the ones their budget gives today (made "
             "before the budget changed, or with `--set`/`--config` overrides): kept, and left out of every table above, "
             "since a score at other settings is not comparable with the others'. A run at the budget's settings "
             "has its own run key and never overwrites them.", "",
             "| budget | protocol | env | settings (the run's → the budget's) | method | seeds | score |",
             "|---|---|---|---|---|---|---|"]
    for (budget, protocol, env, change, method), recs in sorted(
            by.items(), key=lambda kv: (kv[0][0], kv[0][1], env_order({kv[0][2]}), kv[0][3], *ordered([kv[0][4].split(' (sweep ')[0]]), kv[0][4])):
        seeds = ",".join(str(r.seed) for r in sorted(recs, key=lambda r: r.seed))
        lines.append(f"| {budget} | {protocol} | {env} | {change} | {method} | {seeds} | {cell(recs)} |")
    return lines
