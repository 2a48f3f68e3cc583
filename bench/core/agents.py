"""Build SB3 agents from an `AlgoSpec`: the one place that turns spec data into constructor arguments.

Used by expert training and, later, RL on learned rewards, so both train with the same settings (paper App. A).
"""

from __future__ import annotations

import inspect
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from stable_baselines3 import PPO, SAC, TD3
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.logger import Logger
from stable_baselines3.common.noise import NormalActionNoise
from stable_baselines3.common.utils import LinearSchedule
from stable_baselines3.common.vec_env import VecEnv

from bench.core.envs import AlgoSpec, EnvSpec
from bench.core.errors import BenchError

ALGOS: dict[str, type[BaseAlgorithm]] = {"PPO": PPO, "TD3": TD3, "SAC": SAC}


HARNESS_KEYS = {"action_noise_std"}
"""Hyperparameters the harness turns into constructor arguments itself (`resolve_hyperparams`)."""


def check_hyperparams(algo: str, hyperparams: Mapping[str, Any], where: str) -> None:
    """One line for an RL algorithm the harness has not, a keyword its constructor does not take, or a value of the
    wrong kind for a numeric parameter — when the budget is built, not after reward learning has run."""
    if algo not in ALGOS:
        raise BenchError(f"{where}: unknown RL algorithm '{algo}' (choose from {', '.join(ALGOS)})")
    params = inspect.signature(ALGOS[algo].__init__).parameters
    for key, value in hyperparams.items():
        if key in HARNESS_KEYS:
            continue
        if key not in params or key in ("self", "policy", "env"):
            raise BenchError(f"{where}: {algo} takes no parameter '{key}'")
        default = params[key].default
        numeric = isinstance(default, int | float) and not isinstance(default, bool)
        schedule = isinstance(value, str) and value.startswith("lin_")
        if numeric and not schedule and (not isinstance(value, int | float) or isinstance(value, bool)):
            raise BenchError(f"{where}: {algo}'s '{key}' must be a number (or lin_<x>), got {value!r}")
        if schedule:
            try:
                float(value[4:])
            except ValueError:
                raise BenchError(f"{where}: {algo}'s '{key}': lin_<x> needs a number x, got {value!r}") from None


def resolve_hyperparams(algo: AlgoSpec, action_space: gym.Space, timesteps: int) -> dict[str, Any]:
    """Constructor kwargs: `lin_<x>` → linear schedule from x to 0, `action_noise_std` → Gaussian noise."""
    kwargs: dict[str, Any] = {}
    for key, value in algo.hyperparams.items():
        if isinstance(value, str) and value.startswith("lin_"):
            kwargs[key] = LinearSchedule(float(value[4:]), 0.0, 1.0)
        elif key == "action_noise_std":
            assert isinstance(action_space, gym.spaces.Box)
            half_range = (action_space.high - action_space.low) / 2
            kwargs["action_noise"] = NormalActionNoise(np.zeros(action_space.shape), value * half_range)
        else:
            kwargs[key] = value
    if kwargs.get("learning_starts", 0) >= timesteps:
        # A short (smoke) budget still makes gradient updates: start learning half-way.
        kwargs["learning_starts"] = timesteps // 2
    if "buffer_size" in kwargs:
        kwargs["buffer_size"] = min(kwargs["buffer_size"], max(timesteps, 1))
    return kwargs


def make_env(spec: EnvSpec, n_envs: int, seed: int, wrapper: Any = None, for_rl: bool = False) -> VecEnv:
    """`n_envs` copies of the env under the spec's protocol (SB3 wraps each in a Monitor); `for_rl`: the env RL on
    a learned reward trains in (`EnvSpec.make_for_rl`)."""
    return make_vec_env(spec.make_for_rl if for_rl else spec.make, n_envs=n_envs, seed=seed, wrapper_class=wrapper)


def build_agent(
    algo: AlgoSpec, env: VecEnv, timesteps: int, seed: int, device: str = "auto", tensorboard: Path | None = None
) -> BaseAlgorithm:
    kwargs = resolve_hyperparams(algo, env.action_space, timesteps)
    cls = ALGOS[algo.algo]
    return _without_log_folder(cls(
        "MlpPolicy", env, seed=seed, device=device, verbose=0,
        tensorboard_log=str(tensorboard) if tensorboard else None, **kwargs,
    ))


def load_agent(algo: str, path: Path, env: VecEnv | None = None, device: str = "auto", force_reset: bool = True
               ) -> BaseAlgorithm:
    """`force_reset=False` keeps the saved `_last_obs`: for envs put back mid-episode (`bench.core.snapshot`)."""
    return _without_log_folder(ALGOS[algo].load(str(path), env=env, device=device, force_reset=force_reset))


def _without_log_folder(model: BaseAlgorithm) -> BaseAlgorithm:
    """Without TensorBoard, SB3's default logger makes an empty /tmp/SB3-<time> folder on every `learn`, one per run
    of the grid; a logger with no outputs records the same values and writes nothing."""
    if model.tensorboard_log is None:
        model.set_logger(Logger(folder=None, output_formats=[]))
    return model
