"""Records the report could not read, named by path (a corrupted record is never fatal)."""

from __future__ import annotations

from bench.report.records import Report


def render(report: Report) -> list[str]:
    if not report.got.problems:
        return []
    return ["## Records that could not be read", "", *[f"- {p}" for p in report.got.problems], ""]
