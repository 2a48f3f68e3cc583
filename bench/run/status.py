"""`bench status`: the unfinished, resumable work under a results directory, read from its checkpoints.

Expert training (experts/ENV/NAME/checkpoint/), reward learning (runs/.../work/*.pt, SOLO-IRL and LogReg-IRL),
GAIL/AIRL (runs/.../work/{gail,airl}/checkpoint.pt) and RL on a learned reward (runs/.../work/rl/). Rerunning the command that started a piece of work continues it.
With `--diagnose`, a reward-learning checkpoint's networks are scored as a finished run's are (ROC-AUC of held-out
expert vs random-policy states), so an hours-long fit shows early whether its f, and later r̃, rank states the
right way round.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from bench.core import demos, snapshot
from bench.core.config import load_budget
from bench.core.envs import get_spec
from bench.core.store import RunPath, read_json
from bench.run.inputs import diagnostic_files
from bench.run.pipeline import ATTEMPTS
from bench.stages import resumable
from bench.stages.diagnostics import auc
from methods.adversarial import CHECKPOINT, RoundCheckpoint
from methods.lmdp import Checkpoint


@dataclass(frozen=True)
class Unfinished:
    kind: str
    """"expert", "reward learning", "adversarial" or "RL"."""
    where: str
    """The expert's or run's directory, relative to the results directory."""
    stage: str
    done: int
    total: int | None
    wall_s: float | None
    age_s: float
    """Seconds since the checkpoint was last written (a running job writes it every few minutes)."""
    file: Path
    """The checkpoint file it was read from."""
    problem: str | None = None
    """Why the checkpoint could not be read (it is then shown, not skipped)."""


def _read(kind: str, where: Path, results: Path, file: Path, read) -> Unfinished:
    age = time.time() - file.stat().st_mtime
    rel = str(where.relative_to(results))
    try:
        stage, done, total, wall = read(file)
    except Exception as e:  # a half-written or foreign file: report it, keep listing the rest
        return Unfinished(kind, rel, "?", 0, None, None, age, file, f"unreadable checkpoint {file.name}: {e}")
    return Unfinished(kind, rel, stage, done, total, wall, age, file)


def unfinished(results: Path) -> list[Unfinished]:
    rows = []
    for f in sorted(results.glob("experts/*/*/checkpoint/progress.json")):
        rows.append(_read("expert", f.parent.parent, results, f,
                          lambda p: ("training", *resumable.progress(p.parent))))
    for f in sorted(results.glob("runs/*/*/*/*/work/*.pt")):
        # once RL has begun, reward learning is over: its last checkpoint stays, but the RL row is the stage running
        if not (f.parent.parent / "record.json").exists() and not (f.parent / "rl" / "progress.json").exists():
            rows.append(_read("reward learning", f.parent.parent, results, f, Checkpoint.progress))
    for f in sorted(results.glob(f"runs/*/*/*/*/work/*/{CHECKPOINT}")):
        run = f.parent.parent.parent  # AIRL-transfer's rounds are over once its RL has begun, as above
        if not (run / "record.json").exists() and not (run / "work" / "rl" / "progress.json").exists():
            rows.append(_read("adversarial", f.parent.parent.parent, results, f, RoundCheckpoint.progress))
    for f in sorted(results.glob("runs/*/*/*/*/work/rl/progress.json")):
        rows.append(_read("RL", f.parent.parent.parent, results, f,
                          lambda p: (f"RL, {snapshot.resume_label(resumable.resumes_exactly(p.parent))}",
                                     *resumable.progress(p.parent))))
    return rows


def diagnose(results: Path, u: Unfinished) -> dict[str, float] | str:
    """ROC-AUC of f, and in stage 2 of r̃ ({"f": …, "r": …}), of a reward-learning checkpoint, held-out expert vs
    random-policy states of its env and budget, as `reward_diagnostics` scores a finished run (f without
    LogReg-IRL's Eq. 11 constant, which no AUC sees); or why it cannot be scored."""
    run = RunPath.parse(Path(u.where))
    env_id, budget = run.env_id, run.budget
    attempts = results / u.where / "work" / ATTEMPTS
    # The protocol is in the run's attempts (runs started before that was logged ran under `paper`).
    protocol = read_json(attempts)[-1].get("protocol", "paper") if attempts.exists() else "paper"
    spec = get_spec(env_id).under(protocol)
    paths = diagnostic_files(env_id, load_budget(budget, {"protocol": protocol}), results)
    if missing := [p for p in paths if not p.exists()]:
        return (f"no {missing[0].relative_to(results)} yet: `bench demos {env_id} --budget {budget} "
                f"--protocol {protocol}` collects it")
    held_out, random = (torch.as_tensor(demos.load(p, spec, user_supplied=False).obs, dtype=torch.float32) for p in paths)
    nets = Checkpoint.networks(u.file)
    return {name: auc(np.asarray(nets[name](held_out)), np.asarray(nets[name](random)))
            for name in ("f", "r") if name in nets}
