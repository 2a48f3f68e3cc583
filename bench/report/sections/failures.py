"""Where the learned rewards that fail, fail: per method × env, the runs below `FAILED_BELOW` normalised, by their
reward or by their RL (`measures.failure_lies_with`), and of the failures by the reward, those that pay the fall."""

from __future__ import annotations

from bench.report.fmt import template
from bench.report.measures import FAILED_BELOW, FAILURES_TITLE, FailedRun, failed_runs
from bench.report.records import Part, Report, envs_in, ordered

HOW_TO_READ = ("Where learned rewards fail", template("failures", FAILED_BELOW=FAILED_BELOW))


def render(report: Report, part: Part) -> list[str]:
    failed = failed_runs(report.runs(part))
    if not failed:
        return []
    rows = ["| method | env | runs below | by the reward | pays RL's fall | pays the ladder's falls too | constant "
            "reward | by RL | unattributed |", "|---|---|---|---|---|---|---|---|---|"]
    cells: dict[tuple[str, str], list[FailedRun]] = {}
    for f in failed:
        cells.setdefault((f.record.method, f.record.env), []).append(f)
    methods, envs = ordered(m for m, _ in cells), envs_in([f.record for f in failed])
    for (method, env), runs in sorted(cells.items(), key=lambda c: (methods.index(c[0][0]), envs.index(c[0][1]))):
        rows.append(f"| {method} | {env} | {len(runs)} | " + " | ".join(_counts(runs)) + " |")
    return [f"### {part.subheading(FAILURES_TITLE)}", "", *rows, ""]


def _k_of_m(values: list[bool | None]) -> str:
    measured = [v for v in values if v is not None]
    return f"{sum(measured)} of {len(measured)}" if measured else "–"


def _counts(runs: list[FailedRun]) -> list[str]:
    by_reward = [f for f in runs if f.lies_with == "reward"]
    return [str(len(by_reward)), _k_of_m([f.pays_fall for f in by_reward]),
            _k_of_m([f.pays_ladder_fall for f in by_reward if f.pays_fall]), str(sum(f.constant for f in by_reward)),
            str(sum(f.lies_with == "RL" for f in runs)), str(sum(f.lies_with is None for f in runs))]
