"""Demonstrations: expert and random-policy trajectories, stored as plain .npz (no pickle), validated on load.

File format (every array has one row per transition, N rows in all, episodes back to back):
  obs (N, |S|) float, next_obs (N, |S|) float, acts (N,) int or (N, |A|) float, rewards (N,) float,
  terminated (N,) bool, truncated (N,) bool, and episode_lengths (E,) int summing to N
  (a user file may give episode_starts (N,) bool instead of episode_lengths).
User-supplied demonstrations load through the same validator as our own.
"""

from __future__ import annotations

import hashlib
import stat
import zipfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from bench.core.envs import EnvSpec
from bench.core.errors import BenchError
from bench.core.policies import Policy, RandomPolicy
from bench.core.rollout import absorbing, rollout
from bench.core.seeding import BASELINE_SEED_BASE, DEMO_SEED_BASE, episode_seeds
from bench.core.store import locked, write_npz

ARRAYS = ("obs", "next_obs", "acts", "rewards", "terminated", "truncated")

MAX_FILE_BYTES = 2**30
"""The most a demonstrations file may hold, uncompressed (1 GiB: the paper budget's 1000 Walker2d episodes are about
a third of it). Checked from the archive's headers before any array is read, so a zip bomb costs nothing."""
MAX_MAGNITUDE = 1e15
"""No env's state or action is this large; a finite value beyond it (obs scaled by 1e29) turns every network's
output into NaN."""


@dataclass(frozen=True)
class Demonstrations:
    """Transitions of whole episodes, back to back. Shapes are checked by `validate`."""

    obs: np.ndarray
    next_obs: np.ndarray
    acts: np.ndarray
    rewards: np.ndarray
    terminated: np.ndarray
    truncated: np.ndarray
    episode_lengths: np.ndarray

    def __len__(self) -> int:
        return len(self.obs)

    @property
    def n_episodes(self) -> int:
        return len(self.episode_lengths)

    @property
    def episode_starts(self) -> np.ndarray:
        starts = np.zeros(len(self), dtype=bool)
        starts[np.concatenate([[0], np.cumsum(self.episode_lengths)[:-1]])] = True
        return starts

    @property
    def absorbing(self) -> np.ndarray:
        """Which transitions are in an absorbing state (`bench.core.rollout.absorbing`)."""
        return absorbing(self.obs, self.next_obs)

    @property
    def episode_returns(self) -> np.ndarray:
        return np.add.reduceat(self.rewards, np.concatenate([[0], np.cumsum(self.episode_lengths)[:-1]]))

    def head(self, n: int) -> Demonstrations:
        """The first `n` episodes, whole."""
        if not 1 <= n <= self.n_episodes:
            raise BenchError(f"asked for the first {n} episodes of {self.n_episodes}")
        end = int(np.sum(self.episode_lengths[:n]))
        return Demonstrations(*(getattr(self, k)[:end] for k in ARRAYS), self.episode_lengths[:n].copy())

    def episodes(self) -> list[slice]:
        ends = np.cumsum(self.episode_lengths)
        return [slice(int(e - n), int(e)) for e, n in zip(ends, self.episode_lengths, strict=True)]

    def to_trajectories(self) -> list[Any]:
        """imitation's `TrajectoryWithRew` per episode (obs has one more row than acts)."""
        from imitation.data.types import TrajectoryWithRew

        return [
            TrajectoryWithRew(
                obs=np.concatenate([self.obs[s], self.next_obs[s][-1:]]),
                acts=self.acts[s],
                infos=None,
                terminal=bool(self.terminated[s][-1]),
                rews=self.rewards[s].astype(np.float32),
            )
            for s in self.episodes()
        ]

    def save(self, path: Path) -> None:
        write_npz(path, {k: getattr(self, k) for k in (*ARRAYS, "episode_lengths")})


def from_episodes(episodes: list) -> Demonstrations:
    def cat(attr: str, dtype: Any = None) -> np.ndarray:
        return np.concatenate([np.asarray(getattr(e, attr), dtype=dtype) for e in episodes])

    lengths = np.array([len(e) for e in episodes], dtype=np.int64)
    terminated = np.zeros(lengths.sum(), dtype=bool)
    truncated = np.zeros(lengths.sum(), dtype=bool)
    ends = np.cumsum(lengths) - 1
    terminated[ends] = [e.terminated for e in episodes]
    truncated[ends] = [e.truncated for e in episodes]
    return Demonstrations(
        obs=cat("obs", np.float32),
        next_obs=cat("next_obs", np.float32),
        acts=cat("acts"),
        rewards=cat("rewards", np.float64),
        terminated=terminated,
        truncated=truncated,
        episode_lengths=lengths,
    )


def collect(policy: Policy, spec: EnvSpec, n_episodes: int, seeds: list[int]) -> Demonstrations:
    demos = from_episodes(rollout(policy, spec, seeds[:n_episodes], record=True))
    validate(demos, spec, where=f"{spec.env_id} rollout", user_supplied=False)
    return demos


def collect_expert(expert: Policy, spec: EnvSpec, n_episodes: int, seed: int) -> Demonstrations:
    return collect(expert, spec, n_episodes, episode_seeds(DEMO_SEED_BASE, seed, n_episodes))


def collect_baseline(spec: EnvSpec, n_episodes: int, seed: int) -> Demonstrations:
    """Uniform random policy trajectories: LogReg-IRL's baseline (paper Section 4)."""
    policy = RandomPolicy(spec.spaces[1], seed=BASELINE_SEED_BASE + seed)
    return collect(policy, spec, n_episodes, episode_seeds(BASELINE_SEED_BASE, seed, n_episodes))


def load(path: Path, spec: EnvSpec, user_supplied: bool = True) -> Demonstrations:
    """Load and validate a demonstrations file; any defect is a one-line BenchError naming the file.
    `user_supplied=False` for the harness's own files (collected from the env): `validate`'s bounds check is
    skipped for them."""
    where = str(path)
    if not path.exists():
        raise BenchError(f"{where}: demonstrations file not found")
    if path.is_dir():
        raise BenchError(f"{where}: is a directory, not a .npz file")
    if not stat.S_ISREG(path.stat().st_mode):  # a FIFO or a device would block or never end
        raise BenchError(f"{where}: not a regular file")
    with open(path, "rb") as fh:
        head = fh.read(6)
    if not head.startswith(b"PK"):  # np.load would read a .npy or text file as something else, not as a .npz
        kind = "a single .npy array" if head == b"\x93NUMPY" else "not a zip archive"
        raise BenchError(f"{where}: not a .npz file ({kind}); save named arrays with numpy.savez")
    _check_sizes(path, where)
    try:
        with np.load(path, allow_pickle=False) as data:
            arrays = {k: data[k] for k in data.files}
    except ValueError as e:
        if "pickle" in str(e).lower():
            raise BenchError(f"{where}: holds object arrays that need pickle; store plain numeric arrays") from None
        raise BenchError(f"{where}: not a readable .npz file ({e})") from None
    except (zipfile.BadZipFile, EOFError, OSError) as e:
        raise BenchError(f"{where}: not a readable .npz file, truncated or corrupt ({e})") from None
    missing = [k for k in ARRAYS if k not in arrays]
    if missing:
        raise BenchError(f"{where}: missing array(s) {', '.join(missing)} (needs {', '.join(ARRAYS)})")
    if "episode_lengths" not in arrays and "episode_starts" not in arrays:
        raise BenchError(f"{where}: needs episode_lengths or episode_starts")
    lengths = arrays.get("episode_lengths")
    if "episode_starts" in arrays:
        from_starts = _lengths_from_starts(arrays["episode_starts"], where)
        if lengths is not None and not np.array_equal(np.asarray(lengths), from_starts):
            raise BenchError(f"{where}: episode_lengths and episode_starts both given and they disagree")
        lengths = from_starts
    for name in ("terminated", "truncated"):
        arrays[name] = _flags(arrays[name], name, where)
    demos = Demonstrations(**{k: arrays[k] for k in ARRAYS}, episode_lengths=np.asarray(lengths))
    validate(demos, spec, where, user_supplied)
    return demos


def file_digest(path: Path) -> str:
    """SHA-256 of a file's bytes."""
    digest = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def _check_sizes(path: Path, where: str) -> None:
    """Each member's .npy header against the bytes the archive holds for it, and the total against
    `MAX_FILE_BYTES`, before anything is decompressed: a header that claims 2.5e9 rows in a 5 kB file would
    otherwise allocate 100 GiB."""
    try:
        with zipfile.ZipFile(path) as archive:
            members = [m for m in archive.infolist() if m.filename.endswith(".npy")]
            total = sum(m.file_size for m in members)
            if total > MAX_FILE_BYTES:
                raise BenchError(f"{where}: holds {total / 2**30:.1f} GiB uncompressed, more than the "
                                 f"{MAX_FILE_BYTES / 2**30:.0f} GiB a demonstrations file may hold")
            for m in members:
                with archive.open(m) as fh:
                    version = np.lib.format.read_magic(fh)
                    read_header = (np.lib.format.read_array_header_1_0 if version == (1, 0)
                                   else np.lib.format.read_array_header_2_0)
                    shape, _, dtype = read_header(fh)
                    claimed = int(np.prod(shape, dtype=np.float64)) * dtype.itemsize
                    if claimed > m.file_size:
                        name = m.filename.removesuffix(".npy")
                        raise BenchError(f"{where}: array '{name}' claims shape {shape} ({claimed:,} bytes) but "
                                         f"holds {m.file_size:,}: truncated or corrupt")
    except (zipfile.BadZipFile, EOFError, OSError, ValueError) as e:
        raise BenchError(f"{where}: not a readable .npz file, truncated or corrupt ({e})") from None


def _flags(values: np.ndarray, name: str, where: str) -> np.ndarray:
    """terminated/truncated as booleans: bool, or numbers that are all 0 or 1; one per transition."""
    values = np.asarray(values)
    if values.ndim != 1:
        raise BenchError(f"{where}: array '{name}' has shape {values.shape}, needs one flag per transition (N,)")
    if values.dtype != bool:
        if not np.issubdtype(values.dtype, np.number) or not np.isin(values, (0, 1)).all():
            raise BenchError(f"{where}: array '{name}' must be boolean (or 0/1)")
        values = values.astype(bool)
    return values


def _lengths_from_starts(starts: np.ndarray, where: str) -> np.ndarray:
    starts = np.asarray(starts)
    if starts.ndim != 1:
        raise BenchError(f"{where}: episode_starts has shape {starts.shape}, needs one flag per transition (N,)")
    if starts.dtype != bool and (not np.issubdtype(starts.dtype, np.number) or not np.isin(starts, (0, 1)).all()):
        raise BenchError(f"{where}: episode_starts must be boolean (or 0/1)")
    starts = starts.astype(bool)
    if len(starts) == 0 or not starts[0]:
        raise BenchError(f"{where}: episode_starts must be true at the first transition")
    idx = np.flatnonzero(starts)
    return np.diff(np.append(idx, len(starts)))


def validate(d: Demonstrations, spec: EnvSpec, where: str, user_supplied: bool = True) -> None:
    """Shapes against the env's spaces, finite values, episode bookkeeping, consecutive obs chaining; for a
    user's file also the observation bounds. Data the env produced is never rejected for leaving the bounds its
    observation space declares: gymnasium envs may (LunarLander-v3's x reaches 2.51 of its declared ±2.5)."""
    obs_space, act_space = spec.spaces
    n = len(d.obs)
    if n == 0:
        raise BenchError(f"{where}: no transitions")
    for name in ARRAYS:
        arr = getattr(d, name)
        if arr.dtype == object:
            raise BenchError(f"{where}: array '{name}' has dtype object")
        if arr.ndim == 0:
            raise BenchError(f"{where}: array '{name}' is a single value, needs one row per transition")
        if len(arr) != n:
            raise BenchError(f"{where}: array '{name}' has {len(arr)} rows, obs has {n}")
    for name in ("obs", "next_obs"):
        arr = getattr(d, name)
        if arr.shape[1:] != obs_space.shape:
            raise BenchError(
                f"{where}: {name} has shape {arr.shape[1:]} per step, {spec.env_id} observations are {obs_space.shape}"
            )
    if isinstance(act_space, gym.spaces.Discrete):
        if d.acts.ndim != 1 or not np.issubdtype(d.acts.dtype, np.integer):
            raise BenchError(f"{where}: acts must be integers of shape (N,) for {spec.env_id}")
        if d.acts.min() < act_space.start or d.acts.max() >= act_space.start + act_space.n:
            raise BenchError(f"{where}: acts outside {spec.env_id}'s {act_space.n} discrete actions")
    else:
        if d.acts.shape[1:] != act_space.shape:
            raise BenchError(
                f"{where}: acts have shape {d.acts.shape[1:]} per step, {spec.env_id} actions are {act_space.shape}"
            )
    for name in ("obs", "next_obs", "acts", "rewards"):
        arr = getattr(d, name)
        if not np.issubdtype(arr.dtype, np.number) or np.issubdtype(arr.dtype, np.complexfloating):
            raise BenchError(f"{where}: array '{name}' is not real-valued numeric ({arr.dtype})")
        if not np.all(np.isfinite(arr)):
            bad = int(np.flatnonzero(~np.isfinite(arr.reshape(n, -1)).all(axis=1))[0])
            raise BenchError(f"{where}: array '{name}' has NaN or inf values (first at transition {bad})")
    if n > 1 and not np.ptp(d.obs.reshape(n, -1), axis=0).any():
        raise BenchError(f"{where}: every state is the same (obs has no variance in any dimension): nothing tells "
                         "one state from another, and methods that standardise states divide by zero")
    if d.rewards.ndim != 1:
        raise BenchError(f"{where}: rewards have shape {d.rewards.shape}, need one per transition (N,)")
    for name in ("obs", "next_obs") if user_supplied else ():
        _check_bounds(getattr(d, name), obs_space, f"{where}: {name}", spec)
    for name in ("obs", "next_obs", "acts", "rewards"):  # finite, within unbounded spaces, and still absurd
        arr = getattr(d, name)
        if np.any(np.abs(arr) > MAX_MAGNITUDE):
            bad = int(np.flatnonzero((np.abs(arr.reshape(n, -1)) > MAX_MAGNITUDE).any(axis=1))[0])
            raise BenchError(f"{where}: array '{name}' has values beyond ±{MAX_MAGNITUDE:g} (first at transition "
                             f"{bad}): no env's states or actions are that large")
    if isinstance(act_space, gym.spaces.Box) and (
        np.any(d.acts < act_space.low - 1e-6) or np.any(d.acts > act_space.high + 1e-6)
    ):
        raise BenchError(f"{where}: acts outside {spec.env_id}'s action bounds")
    lengths = np.asarray(d.episode_lengths)
    if lengths.ndim != 1 or len(lengths) == 0 or not np.issubdtype(lengths.dtype, np.integer):
        raise BenchError(f"{where}: episode_lengths must be a non-empty integer array")
    if np.any(lengths <= 0):
        i = int(np.flatnonzero(lengths <= 0)[0])
        raise BenchError(f"{where}: episode {i} has length {int(lengths[i])} (lengths must be positive)")
    if int(lengths.sum()) != n:
        raise BenchError(f"{where}: episode_lengths sum to {int(lengths.sum())}, there are {n} transitions")
    ends = np.cumsum(lengths) - 1
    mid = np.ones(n, dtype=bool)
    mid[ends] = False
    if np.any((d.terminated | d.truncated) & mid):
        raise BenchError(f"{where}: an episode is marked terminated or truncated before its last transition")
    chained = mid[:-1]
    if np.any(d.next_obs[:-1][chained] != d.obs[1:][chained]):
        raise BenchError(f"{where}: next_obs[t] != obs[t+1] inside an episode (transitions out of order?)")


def _check_bounds(arr: np.ndarray, space: gym.Space, where: str, spec: EnvSpec) -> None:
    """Observations outside the env's observation-space bounds (e.g. CartPole's θ beyond ±0.418) are not states
    of this env: name the first dimension and transition that leaves them."""
    if not isinstance(space, gym.spaces.Box):
        return
    flat = arr.reshape(len(arr), -1)
    low, high = space.low.ravel(), space.high.ravel()
    outside = (flat < low - 1e-6) | (flat > high + 1e-6)
    if outside.any():
        t, dim = (int(i[0]) for i in np.nonzero(outside))
        raise BenchError(f"{where} dimension {dim} is {flat[t, dim]:.4g} at transition {t}, outside {spec.env_id}'s "
                         f"observation bounds [{low[dim]:.4g}, {high[dim]:.4g}] ({spec.protocol} protocol)")


def distance_from(reference: np.ndarray, obs: np.ndarray) -> np.ndarray:
    """RMS distance of each state from the reference states' mean, per dimension in units of their std
    (dimensions the reference never varies are left out)."""
    mean, std = reference.mean(0), reference.std(0)
    keep = std > 1e-6
    return np.sqrt((((obs[:, keep] - mean[keep]) / std[keep]) ** 2).mean(1))


def summary(d: Demonstrations) -> dict:
    returns = d.episode_returns
    return {
        "episodes": d.n_episodes,
        "transitions": len(d),
        "return_mean": float(np.mean(returns)),
        "return_std": float(np.std(returns)),
        "length_mean": float(np.mean(d.episode_lengths)),
    }


def demo_path(results: Path, env_id: str, source: str, n_episodes: int, seed: int) -> Path:
    return results / "demos" / env_id / f"{source}-n{n_episodes}-seed{seed}.npz"


def ensure(path: Path, spec: EnvSpec, make: Any) -> Demonstrations:
    """Load the cached file, or make and save it (demonstrations are shared by every method and run seed)."""
    if path.exists():
        return load(path, spec, user_supplied=False)
    with locked(path.with_name(path.name + ".lock")):  # a concurrent runner makes it once, the other loads it
        if path.exists():
            return load(path, spec, user_supplied=False)
        demos = make()
        demos.save(path)
        return demos
