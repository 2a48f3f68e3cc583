"""SB3 training that survives being killed: expert training and RL on a learned reward both go through here.

A checkpoint directory holds model.zip, replay_buffer.pkl (off-policy algorithms) and progress.json (env steps
done, wall time so far, and whatever state the caller adds, e.g. the learning curve), each written atomically.
A rerun with the same directory loads them and learns the remaining steps.

A resumed run continues the same optimisation but is not bit-identical to an uninterrupted one: SB3 does not save
the envs' state or the RNG streams, so the episodes in progress at the kill are lost and the envs restart from a
reset. Checkpointing itself draws no random numbers, so a run that is never killed is the same with or without it.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.callbacks import BaseCallback, CallbackList
from stable_baselines3.common.off_policy_algorithm import OffPolicyAlgorithm
from stable_baselines3.common.vec_env import VecEnv

from bench.agents import build_agent, load_agent
from bench.envs import AlgoSpec
from bench.store import atomic_write, read_json, write_json

CHECKPOINTS_PER_RUN = 20
MIN_CHECKPOINT_STEPS = 10_000
"""Short runs (smoke) are not checkpointed: rerun from scratch they give exactly the same result."""


def checkpoint_every(timesteps: int) -> int:
    return max(timesteps // CHECKPOINTS_PER_RUN, MIN_CHECKPOINT_STEPS)


@dataclass
class Resumed:
    """The model to train, and what its checkpoint restored (done = 0: a fresh model)."""

    model: BaseAlgorithm
    done: int = 0
    wall_s: float = 0.0
    extra: dict = field(default_factory=dict)


def resume_or_build(
    ckpt: Path | None, algo: AlgoSpec, env: VecEnv, timesteps: int, seed: int, device: str,
    tensorboard: str | None = None,
) -> Resumed:
    """The model saved in `ckpt` (with its replay buffer and progress), or a fresh one when there is none."""
    if ckpt is None or not (ckpt / "progress.json").exists() or not (ckpt / "model.zip").exists():
        return Resumed(build_agent(algo, env, timesteps, seed, device=device, tensorboard=tensorboard))
    state = read_json(ckpt / "progress.json")
    model = load_agent(algo.algo, ckpt / "model.zip", env=env, device=device)
    if isinstance(model, OffPolicyAlgorithm) and (ckpt / "replay_buffer.pkl").exists():
        model.load_replay_buffer(ckpt / "replay_buffer.pkl")
    done, wall = int(state.pop("num_timesteps")), float(state.pop("wall_s"))
    state.pop("total_timesteps", None)
    return Resumed(model, done, wall, state)


def progress(ckpt: Path) -> tuple[int, int | None, float]:
    """(env steps done, steps in all or None for checkpoints older than that field, wall s) of a checkpoint."""
    state = read_json(ckpt / "progress.json")
    return int(state["num_timesteps"]), state.get("total_timesteps"), float(state["wall_s"])


class _Checkpoint(BaseCallback):
    """Saves model, replay buffer and progress (plus `extra()`) every `every` env steps."""

    def __init__(self, ckpt: Path, every: int, total: int, wall_before: float, extra: Callable[[], dict]) -> None:
        super().__init__()
        self.ckpt, self.every, self.total, self.wall_before, self.extra = ckpt, every, total, wall_before, extra
        self.last = 0
        self.t0 = time.monotonic()

    def _on_training_start(self) -> None:
        self.last = self.num_timesteps

    def _on_step(self) -> bool:
        if self.num_timesteps - self.last >= self.every:
            self.save()
        return True

    def save(self) -> None:
        self.last = self.num_timesteps
        model = self.model
        if isinstance(model, OffPolicyAlgorithm):
            atomic_write(self.ckpt / "replay_buffer.pkl", lambda p: model.save_replay_buffer(p))
        atomic_write(self.ckpt / "model.zip", lambda p: model.save(p))
        write_json(self.ckpt / "progress.json", {"num_timesteps": self.num_timesteps, "total_timesteps": self.total,
                                                 "wall_s": self.wall(), **self.extra()})

    def wall(self) -> float:
        return self.wall_before + time.monotonic() - self.t0


def learn_resumably(
    resumed: Resumed, timesteps: int, ckpt: Path | None, every: int,
    callback: BaseCallback | None = None, extra: Callable[[], dict] = dict, progress_bar: bool = False,
) -> float:
    """Learn until `resumed.model` has made `timesteps` env steps in all, checkpointing into `ckpt` (None: never);
    returns the wall time summed over every attempt."""
    saver = _Checkpoint(ckpt, every, timesteps, resumed.wall_s, extra) if ckpt is not None else None
    t0 = time.monotonic()
    remaining = timesteps - resumed.done
    if remaining > 0:
        callbacks = [c for c in (callback, saver) if c is not None]
        resumed.model.learn(remaining, callback=CallbackList(callbacks), reset_num_timesteps=resumed.done == 0,
                    progress_bar=progress_bar)
    return resumed.wall_s + time.monotonic() - t0
