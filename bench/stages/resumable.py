"""SB3 training that survives being killed: expert training and RL on a learned reward both go through here.

A checkpoint directory holds model.zip, replay_buffer.pkl (off-policy algorithms) and progress.json (env steps
done, wall time so far, and whatever state the caller adds, e.g. the learning curve), each written atomically.
A rerun with the same directory loads them and learns the remaining steps.

The replay buffer is the one part too big to keep everywhere (it is never committed, and a checkout on another
machine lacks it). A resume without it first refills the buffer with `learning_starts` transitions (at least one
batch) from the restored policy and its exploration noise, making no updates, so TD3 does not restart its updates on
a handful of transitions; progress.json lists the steps where that happened (`replay_buffer_refilled_at`).

An algorithm trained behind VecNormalize (`AlgoSpec.normalize`) also has vecnormalize.pkl, its running statistics,
so a resumed run normalises as the killed one did.

SB3 saves neither the envs' state nor the RNG streams; envs.pkl holds both (`bench.core.snapshot`), so a resumed
run continues the uninterrupted one bit for bit: the episodes in progress at the kill go on, and every later draw
is the one the uninterrupted run makes. Checkpoints are taken where SB3 is between an update and the next
collection (`on_rollout_start`), the one point where nothing else is in flight. Where the envs cannot be captured
(Box2D) or envs.pkl is missing or older than model.zip, the run resumes as before, from a reset of every env, and
progress.json lists the steps where that happened (`inexact_resumes_at`). Checkpointing itself draws no random
numbers, so a run that is never killed is the same with or without it.
"""

from __future__ import annotations

import pickle
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.callbacks import BaseCallback, CallbackList
from stable_baselines3.common.off_policy_algorithm import OffPolicyAlgorithm
from stable_baselines3.common.vec_env import VecEnv, VecNormalize

from bench.core import snapshot
from bench.core.agents import build_agent, load_agent
from bench.core.envs import AlgoSpec
from bench.core.store import atomic_write, read_json, write_json

REFILLED_KEY = "replay_buffer_refilled_at"
INEXACT_KEY = "inexact_resumes_at"
NORMALIZATION = "vecnormalize.pkl"
ENVS = "envs.pkl"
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
    refilled_at: list[int] = field(default_factory=list)
    """Env steps at which a resume found no replay buffer and refilled it (the last may be this resume's)."""
    refill: int = 0
    """Transitions to collect without updates before learning resumes (0: the buffer was restored)."""
    inexact_at: list[int] = field(default_factory=list)
    """Env steps at which a resume could not restore the envs and RNGs and restarted from a reset (the last may be
    this resume's)."""


def resume_or_build(
    ckpt: Path | None, algo: AlgoSpec, env: VecEnv, timesteps: int, seed: int, device: str,
    tensorboard: str | None = None,
) -> Resumed:
    """The model saved in `ckpt` (with its replay buffer and progress), or a fresh one when there is none."""
    if ckpt is None or not (ckpt / "progress.json").exists() or not (ckpt / "model.zip").exists():
        return Resumed(build_agent(algo, env, timesteps, seed, device=device, tensorboard=tensorboard))
    state = read_json(ckpt / "progress.json")
    done, wall = int(state.pop("num_timesteps")), float(state.pop("wall_s"))
    state.pop("total_timesteps", None)
    saved = _saved_envs(ckpt, done)
    model = load_agent(algo.algo, ckpt / "model.zip", env=env, device=device, force_reset=saved is None)
    refilled_at, refill = list(state.pop(REFILLED_KEY, [])), 0
    inexact_at = list(state.pop(INEXACT_KEY, []))
    if isinstance(model, OffPolicyAlgorithm):
        if (ckpt / "replay_buffer.pkl").exists():
            model.load_replay_buffer(ckpt / "replay_buffer.pkl")
        else:
            refilled_at.append(done)
            refill = max(int(model.learning_starts), int(model.batch_size))
    if saved is not None and int(model.num_timesteps) == done and not refill and snapshot.restore(env, saved["envs"]):
        snapshot.set_rng_state(saved["rng"], model.action_space)  # after `load`, which reseeds them
    else:
        if saved is not None:  # the envs saved belong to another step than the model: start from a reset
            model.set_env(env, force_reset=True)
        inexact_at.append(done)
    return Resumed(model, done, wall, state, refilled_at, refill, inexact_at)


def _saved_envs(ckpt: Path, done: int) -> dict | None:
    """envs.pkl where it belongs to the checkpoint's step (a kill between its write and progress.json's leaves
    one step apart), else None."""
    if not (ckpt / ENVS).exists():
        return None
    try:
        saved = pickle.loads((ckpt / ENVS).read_bytes())
    except Exception:  # half-written by hand, or of code that changed since: resume from a reset
        return None
    return saved if saved["num_timesteps"] == done else None


def normalized(env: VecEnv, ckpt: Path | None, gamma: float, clip_reward: float = 10.0) -> VecNormalize:
    """`env` behind VecNormalize (observations and rewards), with the statistics `ckpt` saved if it has them.
    `clip_reward`: the bound on a scaled reward (SB3's default 10)."""
    if ckpt is not None and (ckpt / NORMALIZATION).exists():
        return VecNormalize.load(str(ckpt / NORMALIZATION), env)
    return VecNormalize(env, gamma=gamma, clip_reward=clip_reward)


def progress(ckpt: Path) -> tuple[int, int | None, float]:
    """(env steps done, steps in all or None for checkpoints older than that field, wall s) of a checkpoint."""
    state = read_json(ckpt / "progress.json")
    return int(state["num_timesteps"]), state.get("total_timesteps"), float(state["wall_s"])


def resumes_exactly(ckpt: Path) -> bool:
    """Whether a resume from `ckpt` puts its envs and RNGs back: envs.pkl of the checkpoint's step is there (an
    off-policy run without its replay buffer still refills it, and that resume is then not exact)."""
    return _saved_envs(ckpt, progress(ckpt)[0]) is not None


class _Checkpoint(BaseCallback):
    """Saves the envs and RNGs (envs.pkl, where they can be captured), model, replay buffer and progress (plus
    `extra()`) every `every` env steps, at the start of a collection."""

    def __init__(self, ckpt: Path, every: int, total: int, resumed: Resumed, extra: Callable[[], dict]) -> None:
        super().__init__()
        self.ckpt, self.every, self.total, self.extra = ckpt, every, total, extra
        self.wall_before, self.refilled_at, self.inexact_at = resumed.wall_s, resumed.refilled_at, resumed.inexact_at
        self.last = 0
        self.t0 = time.monotonic()

    def _on_training_start(self) -> None:
        self.last = self.num_timesteps

    def _on_step(self) -> bool:
        return True

    def _on_rollout_start(self) -> None:
        # Between the last update and the next collection: nothing in flight but the envs, which envs.pkl holds.
        if self.num_timesteps - self.last >= self.every:
            self.save()

    def save(self) -> None:
        self.last = self.num_timesteps
        model = self.model
        envs = snapshot.capture(model.get_env())
        if envs is None:
            (self.ckpt / ENVS).unlink(missing_ok=True)
        else:
            blob = pickle.dumps({"num_timesteps": self.num_timesteps, "envs": envs,
                                 "rng": snapshot.rng_state(model.action_space)})
            atomic_write(self.ckpt / ENVS, lambda p: p.write_bytes(blob))
        if isinstance(model, OffPolicyAlgorithm):
            atomic_write(self.ckpt / "replay_buffer.pkl", lambda p: model.save_replay_buffer(p))
        if (norm := model.get_vec_normalize_env()) is not None:
            atomic_write(self.ckpt / NORMALIZATION, lambda p: norm.save(p))
        atomic_write(self.ckpt / "model.zip", lambda p: model.save(p))
        write_json(self.ckpt / "progress.json", {"num_timesteps": self.num_timesteps, "total_timesteps": self.total,
                                                 "wall_s": self.wall(), **self.extra(),
                                                 **({REFILLED_KEY: self.refilled_at} if self.refilled_at else {}),
                                                 **({INEXACT_KEY: self.inexact_at} if self.inexact_at else {})},
                   indent=None)  # it holds the RL curve so far, as curves.json does

    def wall(self) -> float:
        return self.wall_before + time.monotonic() - self.t0


def learn_resumably(
    resumed: Resumed, timesteps: int, ckpt: Path | None, every: int,
    callback: BaseCallback | None = None, extra: Callable[[], dict] = dict, progress_bar: bool = False,
) -> float:
    """Learn until `resumed.model` has made `timesteps` env steps in all, checkpointing into `ckpt` (None: never);
    returns the wall time summed over every attempt."""
    saver = _Checkpoint(ckpt, every, timesteps, resumed, extra) if ckpt is not None else None
    callbacks = [c for c in (callback, saver) if c is not None]
    model, t0 = resumed.model, time.monotonic()
    remaining = timesteps - resumed.done
    if resumed.refill and remaining > 0:
        steps, updates = min(resumed.refill, remaining), model.gradient_steps
        model.gradient_steps = 0  # SB3 collects with the policy (past learning_starts) and trains not at all
        try:
            model.learn(steps, callback=CallbackList(callbacks), reset_num_timesteps=False, progress_bar=progress_bar)
        finally:
            model.gradient_steps = updates
        remaining -= steps
    if remaining > 0:
        model.learn(remaining, callback=CallbackList(callbacks), reset_num_timesteps=resumed.done == 0,
                    progress_bar=progress_bar)
    return resumed.wall_s + time.monotonic() - t0
