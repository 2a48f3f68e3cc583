"""The data-bound control (`reward-regression`): it recovers a reward that is a function of the state from exactly
the states it is given, measures how much of the reward the state explains, and fails where the targets carry no
information about the states (shuffled)."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from bench.core.demos import Demonstrations
from bench.core.envs import get_spec
from methods.base import RunLog, Task
from methods.reward_regression import RewardRegression, RewardRegressionConfig, r_squared

W = np.array([1.5, -2.0, 0.5, 0.0])
TOLERANCE = 0.05
"""The fit's mean squared error on fresh states, against the reward's variance of ~6.5 over them (R² ≥ 0.99)."""


def _set(rng: np.random.Generator, episodes: int, length: int, scale: float, shuffle: bool) -> Demonstrations:
    obs = rng.normal(0.0, scale, (episodes * length, 4)).astype(np.float32)
    rewards = obs @ W
    if shuffle:
        rewards = rng.permutation(rewards)
    n = len(obs)
    return Demonstrations(obs, obs, np.zeros(n, dtype=np.int64), rewards, np.zeros(n, dtype=bool),
                          np.zeros(n, dtype=bool), np.full(episodes, length, dtype=np.int64))


def _fit(shuffle: bool, seed: int = 0):
    rng = np.random.default_rng(seed)
    expert, baseline = _set(rng, 5, 200, 1.0, shuffle), _set(rng, 5, 200, 1.0, shuffle)
    log = RunLog()
    cfg = RewardRegressionConfig(hidden=64, steps=1500, batch_size=256)
    task = Task(get_spec("CartPole-v1"), expert, baseline, torch.device("cpu"), None)
    return RewardRegression().fit(task, cfg, seed, log).reward, log


@pytest.mark.parametrize("shuffle", [False, True])
def test_a_linear_state_reward_is_recovered_and_shuffled_targets_are_not(shuffle):
    reward, log = _fit(shuffle)
    fresh = np.random.default_rng(99).normal(0.0, 1.0, (2000, 4)).astype(np.float32)
    mse = float(np.mean((reward.reward(fresh, None, fresh) - fresh @ W) ** 2))
    if shuffle:
        assert mse > 1.0 and log.metrics["r2_held_out"] < 0.1
    else:
        assert mse < TOLERANCE and log.metrics["r2_held_out"] > 0.98
    assert log.curves["regression_mse"]  # the loss is logged


def test_r_squared_has_its_known_values():
    target = np.array([1.0, 2.0, 3.0, 4.0])
    assert r_squared(target, target) == 1.0
    assert r_squared(np.full(4, 2.5), target) == 0.0
    assert r_squared(target[::-1], target) == pytest.approx(-3.0)  # SSE 20 against SST 5
