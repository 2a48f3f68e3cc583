"""How many runs keep their learned reward: a new reward diagnostic needs the reward itself, and a run whose reward
is not kept must be relearned (`bench rl-length --relearn`'s check) before one can be computed for it."""

from __future__ import annotations

from collections import Counter

from bench.core.store import KEPT_REWARD_FILE
from bench.report.records import Report, method_info


def render(report: Report) -> list[str]:
    learners = [r for r in report.got.records if (i := method_info(r.method)) is not None and i.learns_reward]
    if not learners:
        return []
    runs, kept = Counter(), Counter()
    for r in learners:
        section = (r.budget, r.protocol)
        runs[section] += 1
        kept[section] += r.dir is not None and (r.dir / KEPT_REWARD_FILE).exists()
    lines = ["## Learned rewards kept", "",
             f"Runs whose learned reward is committed beside their record (`{KEPT_REWARD_FILE}`, half precision; "
             "`methods.base.load_reward` reads it), of the runs at today's settings that learn one: the others "
             "need their reward learned again before a new diagnostic can be computed for them.", "",
             "| budget | protocol | runs that learn a reward | reward kept | not kept |", "|---|---|---|---|---|"]
    for (budget, protocol), n in sorted(runs.items()):
        k = kept[(budget, protocol)]
        lines.append(f"| `{budget}` | `{protocol}` | {n} | {k} | {n - k} |")
    return [*lines, ""]
