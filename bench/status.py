"""`bench status`: the unfinished, resumable work under a results directory, read from its checkpoints.

Expert training (experts/ENV/NAME/checkpoint/), reward learning (runs/.../work/*.pt, SOLO-IRL and LogReg-IRL) and
RL on a learned reward (runs/.../work/rl/). Rerunning the command that started a piece of work continues it.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path

from bench import resumable
from methods.lmdp import Checkpoint


@dataclass(frozen=True)
class Unfinished:
    kind: str
    """"expert", "reward learning" or "RL"."""
    where: str
    """The expert's or run's directory, relative to the results directory."""
    stage: str
    done: int
    total: int | None
    wall_s: float | None
    age_s: float
    """Seconds since the checkpoint was last written (a running job writes it every few minutes)."""
    problem: str | None = None
    """Why the checkpoint could not be read (it is then shown, not skipped)."""


def _read(kind: str, where: Path, results: Path, file: Path, read) -> Unfinished:
    age = time.time() - file.stat().st_mtime
    rel = str(where.relative_to(results))
    try:
        stage, done, total, wall = read(file)
    except Exception as e:  # a half-written or foreign file: report it, keep listing the rest
        return Unfinished(kind, rel, "?", 0, None, None, age, f"unreadable checkpoint {file.name}: {e}")
    return Unfinished(kind, rel, stage, done, total, wall, age)


def unfinished(results: Path) -> list[Unfinished]:
    rows = []
    for f in sorted(results.glob("experts/*/*/checkpoint/progress.json")):
        rows.append(_read("expert", f.parent.parent, results, f,
                          lambda p: ("training", *resumable.progress(p.parent))))
    for f in sorted(results.glob("runs/*/*/*/*/work/*.pt")):
        if not (f.parent.parent / "record.json").exists():
            rows.append(_read("reward learning", f.parent.parent, results, f, Checkpoint.progress))
    for f in sorted(results.glob("runs/*/*/*/*/work/rl/progress.json")):
        rows.append(_read("RL", f.parent.parent.parent, results, f,
                          lambda p: ("RL", *resumable.progress(p.parent))))
    return rows
