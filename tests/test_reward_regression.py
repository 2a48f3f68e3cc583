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

W = np.array([0.0, -2.0, 0.5, 0.0])
TOLERANCE = 0.05
"""The fit's mean squared error on fresh states of both regions, against the reward's variance of ~9 over them."""


def true_reward(obs: np.ndarray) -> np.ndarray:
    """1.5·|s₀| + W·s: a V in the first dimension, so that a fit to one side of it alone extrapolates wrongly."""
    return 1.5 * np.abs(obs[:, 0]) + obs @ W


def _set(rng: np.random.Generator, episodes: int, length: int, side: float, shuffle: bool) -> Demonstrations:
    """Episodes whose first dimension lies on one side of 0 (about `side`), the others standard normal."""
    obs = rng.normal(0.0, 1.0, (episodes * length, 4)).astype(np.float32)
    obs[:, 0] = side + 0.5 * obs[:, 0]
    rewards = true_reward(obs)
    if shuffle:
        rewards = rng.permutation(rewards)
    n = len(obs)
    return Demonstrations(obs, obs, np.zeros(n, dtype=np.int64), rewards, np.zeros(n, dtype=bool),
                          np.zeros(n, dtype=bool), np.full(episodes, length, dtype=np.int64))


def _fit(shuffle: bool, with_baseline: bool = True, seed: int = 0):
    """Expert states on the right of the V, baseline states on its left."""
    rng = np.random.default_rng(seed)
    expert, baseline = _set(rng, 5, 200, 2.0, shuffle), _set(rng, 5, 200, -2.0, shuffle)
    log = RunLog()
    cfg = RewardRegressionConfig(hidden=64, steps=1500, batch_size=256)
    task = Task(get_spec("CartPole-v1"), expert, baseline if with_baseline else None, torch.device("cpu"), None)
    return RewardRegression().fit(task, cfg, seed, log).reward, log


def _fresh_mse(reward) -> float:
    rng = np.random.default_rng(99)
    fresh = np.concatenate([_set(rng, 1, 1000, side, False).obs for side in (2.0, -2.0)])
    return float(np.mean((reward.reward(fresh, None, fresh) - true_reward(fresh)) ** 2))


@pytest.mark.parametrize("shuffle", [False, True])
def test_a_state_reward_is_recovered_from_both_sets_and_shuffled_targets_are_not(shuffle):
    reward, log = _fit(shuffle)
    mse = _fresh_mse(reward)
    if shuffle:
        assert mse > 1.0 and log.metrics["r2_held_out"] < 0.1
    else:
        assert mse < TOLERANCE and log.metrics["r2_held_out"] > 0.98
    assert log.curves["regression_mse"]  # the loss is logged


def test_the_baseline_states_are_fitted_too():
    """Without the baseline's states (the left side of the V) the fit extrapolates the right side's slope there:
    a control that regressed on the demonstrations alone would fail the bound above."""
    reward, _ = _fit(False, with_baseline=False)
    assert _fresh_mse(reward) > 1.0


def test_r_squared_has_its_known_values():
    target = np.array([1.0, 2.0, 3.0, 4.0])
    assert r_squared(target, target) == 1.0
    assert r_squared(np.full(4, 2.5), target) == 0.0
    assert r_squared(target[::-1], target) == pytest.approx(-3.0)  # SSE 20 against SST 5
