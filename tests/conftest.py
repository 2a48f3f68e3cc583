"""Shared fixtures: a hand-written CartPole controller that scores 500 (a free, instant expert)."""

from __future__ import annotations

import os

import numpy as np
import pytest
import torch

os.environ.setdefault("CI", "true")
torch.set_num_threads(1)  # tests run beside other processes; oversubscribed OpenMP threads crawl


class CartPolePD:
    """a = 1 iff θ + 0.5 θ̇ + 0.01 x + 0.1 ẋ > 0: balances CartPole-v1 for all 500 steps."""

    def act(self, obs: np.ndarray) -> np.ndarray:
        return (obs[:, 2] + 0.5 * obs[:, 3] + 0.01 * obs[:, 0] + 0.1 * obs[:, 1] > 0).astype(np.int64)


@pytest.fixture
def cartpole_pd() -> CartPolePD:
    return CartPolePD()


@pytest.fixture(scope="session")
def cartpole_demos():
    from bench.core import demos
    from bench.core.envs import get_spec

    return demos.collect_expert(CartPolePD(), get_spec("CartPole-v1"), n_episodes=4, seed=0)
