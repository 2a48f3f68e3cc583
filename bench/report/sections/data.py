"""The data the runs learned and were diagnosed from, and what share of it is absorbing states.

Under the `fixed` protocol an episode goes on after the env's own end in an absorbing state until the horizon, and
those steps are in the data like any other: an expert that reaches the end of BipedalWalker's track early spends
the rest of its 1600 steps there. Methods learn from them and the reward diagnostics' AUCs count them, so the share
is stated beside the results.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

from bench.core import demos as demos_mod
from bench.core.config import load_budget
from bench.core.envs import get_spec
from bench.core.errors import BenchError
from bench.report.records import Report
from bench.run.inputs import DataFiles, data_files

ROLES = {"demonstrations": "demonstrations", "held_out_expert": "held-out expert",
         "random_policy": "random policy"}
"""Each `DataFiles` field as the table names it."""


def render(report: Report) -> list[str]:
    data = data_table([(r.budget, r.protocol, r.env) for r in report.got.records], report.results)
    return ["## Demonstrations and diagnostic data", "", *data, ""] if data else []


def data_table(runs: list[tuple[str, str, str]], results: Path) -> list[str]:
    """One row per (budget, protocol, env) the runs cover and data file of it that exists."""
    rows = []
    for budget, protocol, env in sorted(set(runs)):
        files = data_files(env, load_budget(budget, {"protocol": protocol}), results)
        for field in dataclasses.fields(DataFiles):
            path = getattr(files, field.name)
            if path.exists():
                rows.append(f"| `{budget}` | `{protocol}` | {env} | {ROLES[field.name]} | "
                            f"{_describe(path, env, protocol)} |")
    if not rows:
        return []
    return ["| budget | protocol | env | data | episodes (ended by the env) | transitions | mean length | "
            "true return (mean ± std) | absorbing transitions |",
            "|---|---|---|---|---|---|---|---|---|", *rows, "",
            "Absorbing transitions: those whose next state is the state itself in every dimension: under `fixed`, "
            "the steps after the env's own end (a fall, or the end of BipedalWalker's track), whose observation the "
            "absorbing wrapper repeats with true reward 0. Methods learn from them like any other transition, and "
            "the AUCs of the reward diagnostics (held-out expert against random-policy states) count them: where "
            "both files are mostly absorbing, those AUCs weigh how a reward ranks the few end states (the track's "
            "end against where walkers fell) as much as how it ranks the walking."]


def _describe(path: Path, env: str, protocol: str) -> str:
    try:
        d = demos_mod.load(path, get_spec(env).under(protocol), user_supplied=False)
    except BenchError as e:
        return f"unreadable: {e} | | | |"
    info = demos_mod.summary(d)
    ended = sum(bool(d.terminated[s][-1]) for s in d.episodes())
    return (f"{info['episodes']} ({ended}) | {info['transitions']:,} | {info['length_mean']:.0f} | "
            f"{info['return_mean']:.2f} ± {info['return_std']:.2f} | {d.absorbing.mean():.1%}")
