"""Where the learned rewards that fail, fail: per method × env, the runs below `FAILED_BELOW` normalised, by their
reward or by their RL (`measures.failure_lies_with`), and of the failures by the reward, those that pay the fall."""

from __future__ import annotations

from collections import Counter

from bench.report.measures import FAILED_BELOW, FAILURES_TITLE, FailedRun, failed_runs
from bench.report.records import Part, Report, envs_in, ordered

HOW_TO_READ = ("Where learned rewards fail", f"Each run on a learned reward (controls and policy learners left out) "
               f"that scores below {FAILED_BELOW} normalised, attributed by the learned reward's own γ-returns (RL's "
               "γ): **by the reward** where it ranks RL's policy at or above the held-out expert episodes (it orders "
               "them wrongly; a reward that came out constant ranks nothing and counts here too), **by RL** where "
               "it ranks the expert above RL's policy and RL did not get there, unattributed where the record has no "
               "γ-return of the policy. Of the failures by the reward whose RL bootstrapped its falls, a reward "
               "*pays RL's fall* where the terminal states RL fell into earn more per step, r(s_T), than its live "
               "steps: falling is what it asks for. Of those, it *pays the ladder's falls too* where the policy "
               "ladder's terminal states earn more than the expert rung's live steps, so a measure over the ladder "
               "can see it; where not, the falls RL found lie where the ladder's noisy experts never fall. Cells "
               "read k of m: k of the m runs where it is measured")


def render(report: Report, part: Part) -> list[str]:
    failed = failed_runs(report.runs(part))
    if not failed:
        return []
    rows = ["| method | env | runs below | by the reward | pays RL's fall | pays the ladder's falls too | constant "
            "reward | by RL | unattributed |", "|---|---|---|---|---|---|---|---|---|"]
    envs = envs_in([f.record for f in failed])
    cells = Counter((f.record.method, f.record.env) for f in failed)
    for method, env in sorted(cells, key=lambda k: (ordered(m for m, _ in cells).index(k[0]), envs.index(k[1]))):
        runs = [f for f in failed if (f.record.method, f.record.env) == (method, env)]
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
