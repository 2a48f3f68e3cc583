"""How many runs keep their learned reward: a new reward diagnostic needs the reward itself, and a run whose reward
is not kept must be relearned (`bench rl-length --relearn`'s check) before one can be computed for it."""

from __future__ import annotations

from collections import Counter, defaultdict

from bench.core.store import KEPT_REWARD_FILE
from bench.report.records import Report, method_info
from bench.run.record import RunRecord


def render(report: Report) -> list[str]:
    learners = [r for r in report.got.records if (i := method_info(r.method)) is not None and i.learns_reward]
    if not learners:
        return []
    runs, kept = Counter(), Counter()
    lost: defaultdict[tuple[str, str], Counter] = defaultdict(Counter)  # per section: where the rest were learned
    for r in learners:
        section = (r.budget, r.protocol)
        runs[section] += 1
        if r.dir is not None and (r.dir / KEPT_REWARD_FILE).exists():
            kept[section] += 1
        else:
            lost[section][learned_on(r)] += 1
    lines = ["## Learned rewards kept", "",
             f"Runs whose learned reward is committed beside their record (`{KEPT_REWARD_FILE}`, half precision; "
             "`methods.base.load_reward` reads it), of the runs at today's settings that learn one: the others "
             "need their reward learned again before a new diagnostic can be computed for them. `bench backfill "
             "--relearn` keeps a relearned reward only where its AUCs equal the record's, which a seed reproduces "
             "on the kind of machine that learned it, not across kinds: the last column says which kinds those are.",
             "", "| budget | protocol | runs that learn a reward | reward kept | not kept | not kept, learned on |",
             "|---|---|---|---|---|---|"]
    for (budget, protocol), n in sorted(runs.items()):
        k = kept[(budget, protocol)]
        machines = "; ".join(f"{m} {c}" for m, c in sorted(lost[(budget, protocol)].items())) or "–"
        lines.append(f"| `{budget}` | `{protocol}` | {n} | {k} | {n - k} | {machines} |")
    return [*lines, ""]


def learned_on(record: RunRecord) -> str:
    """The kind of CPU the run's attempts ran on (`RunRecord.machines`): "several kinds" where they differ, "not
    recorded" for runs made before it was logged."""
    kinds = record.machines
    return kinds[0] if len(kinds) == 1 else "several kinds" if kinds else "not recorded"
