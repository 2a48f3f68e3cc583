"""The library versions of the process that wrote the report."""

from __future__ import annotations

from bench.core.store import versions
from bench.report.records import Report


def render(report: Report) -> list[str]:
    return ["## Library versions (of this report's process)", "", *[f"- {k}: {v}" for k, v in versions().items()],
            ""]
