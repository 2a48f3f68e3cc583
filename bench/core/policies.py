"""Policies the harness evaluates: a structural protocol, SB3 models behind it, and the uniform random policy."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, Protocol, runtime_checkable

import gymnasium as gym
import numpy as np


@runtime_checkable
class Policy(Protocol):
    """Maps a batch of observations (n, |S|) to a batch of actions, deterministically."""

    def act(self, obs: np.ndarray) -> np.ndarray: ...


class SB3Policy:
    """An SB3 model's deterministic action (mean for TD3/SAC, argmax for PPO), on raw observations: a model trained
    behind VecNormalize gets them through `normalize_obs` (its statistics at the end of training)."""

    def __init__(self, model: Any, normalize_obs: Callable[[np.ndarray], np.ndarray] | None = None) -> None:
        self.model, self.normalize_obs = model, normalize_obs

    def act(self, obs: np.ndarray) -> np.ndarray:
        if self.normalize_obs is not None:
            obs = self.normalize_obs(obs)
        actions, _ = self.model.predict(obs, deterministic=True)
        return actions


class RandomPolicy:
    """Uniform random actions (the paper's Random row and LogReg-IRL's baseline policy)."""

    def __init__(self, action_space: gym.Space, seed: int) -> None:
        self.action_space = action_space
        self.rng = np.random.default_rng(seed)

    def act(self, obs: np.ndarray) -> np.ndarray:
        n = len(obs)
        space = self.action_space
        if isinstance(space, gym.spaces.Discrete):
            return space.start + self.rng.integers(0, space.n, size=n)
        if isinstance(space, gym.spaces.Box):
            return self.rng.uniform(space.low, space.high, size=(n, *space.shape)).astype(space.dtype)
        raise TypeError(f"no random policy for {type(space).__name__}")
