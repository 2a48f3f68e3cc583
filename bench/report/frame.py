"""The runs the report counts as one tidy pandas frame, a row per run: what `bench table` exports and what Table 1
is printed from, so that the export and REPORT.md cannot disagree."""

from __future__ import annotations

from pathlib import Path

import pandas as pd

from bench.report import stats
from bench.report.records import main_runs, role, section_key
from bench.run.record import RunRecord

COLUMNS = ("method", "role", "env", "budget", "protocol", "seed", "true_return", "episodes", "normalised",
           "expert_return", "random_return", "run_dir")
"""`role`: reference (the expert and random rows), control, queries-expert (not ranked beside the others) or
method. `true_return`: the seed's mean over its `episodes` evaluation episodes. `normalised`: (true_return −
random_return) / (expert_return − random_return), the references being the env's means over seeds of its Expert and
Random rows within the same budget and protocol; empty where the env has no usable references."""


def runs_frame(records: list[RunRecord], results: Path | None = None) -> pd.DataFrame:
    """One row per run of the grid proper (sweep points left out, as in Table 1), normalised within its budget ×
    protocol; `run_dir` relative to `results` where given."""
    runs = [r for r in main_runs(records) if r.eval is not None]
    by_section: dict[str, list[RunRecord]] = {}
    for r in runs:
        by_section.setdefault(section_key(r), []).append(r)
    rows = []
    for recs in by_section.values():
        ends, _ = stats.reference_scores(recs)
        for r in recs:
            expert, random = ends.get(r.env, (None, None))
            rows.append({
                "method": r.method, "role": role(r.method), "env": r.env, "budget": r.budget,
                "protocol": r.protocol, "seed": r.seed, "true_return": r.score, "episodes": r.eval.n_episodes,
                "normalised": None if expert is None else stats.normalise(r.score, (expert, random)),
                "expert_return": expert, "random_return": random,
                "run_dir": None if r.dir is None else (r.dir.relative_to(results) if results else r.dir).as_posix(),
            })
    frame = pd.DataFrame(rows, columns=list(COLUMNS))
    return frame.sort_values(["budget", "protocol", "env", "method", "seed"], kind="stable", ignore_index=True)
