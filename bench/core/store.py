"""The results layout on disk. Every write is atomic (temp file + rename), so a killed run leaves either the old
file or the new one, never half of one; a run counts as finished only when its record.json exists."""

from __future__ import annotations

import errno
import fcntl
import hashlib
import json
import os
import shutil
import subprocess
import tempfile
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from datetime import datetime, timezone
from functools import cache
from importlib import metadata
from pathlib import Path
from typing import Any

import numpy as np

RECORD = "record.json"
REWARD_FILE = "reward.pt"
"""A finished run's learned reward where the method has one to save (`methods.base.SavableReward`): git-ignored,
paper budget runs' are tens of MB; `methods.base.load_reward` reads it."""
KEPT_REWARD_FILE = "reward-fp16.pt"
"""A run's learned reward in half precision, committed beside its record where its budget says so
(`keep_learned_reward`: quick and paper): reward learning that nothing else keeps (REWARD_FILE is git-ignored)."""
PACKAGES = ("torch", "gymnasium", "stable-baselines3", "numpy", "mujoco", "box2d", "imitation", "irl-bench")


def atomic_write(path: Path, write: Callable[[Path], None]) -> None:
    """Call `write(tmp)` on a temp file beside `path`, then rename it over `path`."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    os.close(fd)
    tmp_path = Path(tmp)
    try:
        try:
            write(tmp_path)
        except RuntimeError as e:  # torch.save reports a failed write so, not as an OSError
            if "write" in str(e) and shutil.disk_usage(path.parent).free < FULL_DISK_BYTES:
                raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(path)) from e
            raise
        os.chmod(tmp_path, 0o644)
        os.replace(tmp_path, path)
    finally:
        tmp_path.unlink(missing_ok=True)


FULL_DISK_BYTES = 64 * 2**20
"""Free space below which a writer's failure (torch's RuntimeError) is read as a full disk."""


def _json_default(o: Any) -> Any:
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, Path):
        return str(o)
    if isinstance(o, tuple | set | frozenset):
        return list(o)
    raise TypeError(f"not JSON serialisable: {type(o).__name__}")


def write_json(path: Path, data: Any, indent: int | None = 2) -> None:
    """`indent=None` writes one compact line: for long curves, which are read by code, not by people."""
    text = json.dumps(data, indent=indent, default=_json_default, sort_keys=True) + "\n"
    atomic_write(path, lambda tmp: tmp.write_text(text))


@contextmanager
def locked(lock_file: Path) -> Iterator[None]:
    """An exclusive advisory lock (flock) held for the block: a second holder waits. Released if killed."""
    lock_file.parent.mkdir(parents=True, exist_ok=True)
    with open(lock_file, "a") as fh:
        fcntl.flock(fh, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(fh, fcntl.LOCK_UN)


def write_npz(path: Path, arrays: dict[str, np.ndarray]) -> None:
    def write(tmp: Path) -> None:
        with open(tmp, "wb") as fh:
            np.savez_compressed(fh, **arrays)

    atomic_write(path, write)


def read_json(path: Path) -> Any:
    return json.loads(path.read_text())


def config_hash(data: Any) -> str:
    """Short stable hash of a config, part of the run key."""
    text = json.dumps(data, default=_json_default, sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()[:10]


def as_written(data: Any) -> Any:
    """`data` as a record's JSON holds it (tuples as lists, mappings as dicts): what a read record compares with."""
    return json.loads(json.dumps(data, default=_json_default, sort_keys=True))


def versions() -> dict[str, str | None]:
    out: dict[str, str | None] = {}
    for pkg in PACKAGES:
        try:
            out[pkg] = metadata.version(pkg)
        except metadata.PackageNotFoundError:
            out[pkg] = None
    return out


def git_commit() -> str | None:
    try:
        res = subprocess.run(
            ["git", "rev-parse", "HEAD"], capture_output=True, text=True, check=True,
            cwd=Path(__file__).resolve().parent,
        )
        return res.stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return None


PACKAGE_DIR = Path(__file__).resolve().parent


def git_dirty(checkout: Path = PACKAGE_DIR) -> bool | None:
    """Whether the package's git tree has uncommitted changes to tracked files outside results/ (None outside a
    git checkout): a record's commit names its code only where this is False. results/ is data, not code: a
    regenerated figure or a run landing there must not mark every later run dirty."""
    try:
        res = subprocess.run(
            ["git", "status", "--porcelain", "--untracked-files=no", "--", ":/", ":(top,exclude)results"],
            capture_output=True, text=True, check=True, cwd=checkout,
        )
        return bool(res.stdout.strip())
    except (OSError, subprocess.CalledProcessError):
        return None


def utc_now() -> str:
    return datetime.now(timezone.utc).isoformat(timespec="seconds")


@cache
def _code_provenance() -> tuple[str | None, bool | None]:
    return git_commit(), git_dirty()


def attempt() -> dict[str, Any]:
    """Who ran this attempt at a job: the code's commit, whether its tree was dirty, and when it started. The
    commit and dirty flag are read once per process, at its first attempt: the code a process runs is what it
    imported then, whatever is edited in the tree while it runs."""
    commit, dirty = _code_provenance()
    return {"git_commit": commit, "git_dirty": dirty, "started_at": utc_now(), "cpu": cpu_name()}


@cache
def cpu_name() -> str:
    """The CPU an attempt ran on and the vector kernels torch picks there ("AMD EPYC, AVX2"): the same code and
    seed reproduce a run bit for bit on one kind of machine, not across kinds (float kernels differ), so a run
    resumed on another machine learns another, equally valid, network."""
    import platform

    import torch

    model = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo") as fh:
            model = next((line.split(":", 1)[1].strip() for line in fh if line.startswith("model name")), model)
    except OSError:
        pass
    return f"{model}, {torch.backends.cpu.get_cpu_capability()}"


def run_dir(results: Path, method: str, env_id: str, budget: str, seed: int, cfg_hash: str) -> Path:
    return results / "runs" / method / env_id / budget / f"seed{seed}-{cfg_hash}"


@dataclass(frozen=True)
class RunPath:
    """A run directory's parts, as `run_dir` composes them: runs/METHOD/ENV/BUDGET/seed<S>-<config hash>."""

    method: str
    env_id: str
    budget: str
    seed: int
    key: str

    @classmethod
    def parse(cls, relative: Path) -> RunPath:
        """`relative`: the run directory under the results directory (`run_dir`'s inverse)."""
        runs, method, env_id, budget, leaf = relative.parts
        seed, _, key = leaf.removeprefix("seed").partition("-")
        if runs != "runs" or not seed.isdigit() or not key:
            raise ValueError(f"{relative} is not a run directory (runs/METHOD/ENV/BUDGET/seed<S>-<key>)")
        return cls(method, env_id, budget, int(seed), key)
