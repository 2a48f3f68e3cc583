"""Records left out because a later finished record of the same run counts (`records.one_record_per_run`)."""

from __future__ import annotations

from bench.report.records import Report


def render(report: Report) -> list[str]:
    if not report.got.superseded:
        return []
    return ["## Superseded records", "", "Left out of every table: a later record of the same run counts.", "",
            "<details><summary>Every superseded record</summary>", "",
            *[f"- {p}" for p in report.got.superseded], "", "</details>", ""]
