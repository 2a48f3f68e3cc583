"""The RL-budget ceiling: the same RL as every reward-learning method, on the env's own reward.

Whatever a learned reward earns, the RL that trains on it (paper Tables 2–3, with the budget's steps) earns at
most about this much on the true reward; a row far below the expert says the RL budget, not the reward, limits
the score. It uses no demonstrations.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from methods import register
from methods.base import Learned, ReportInfo, RunLog, Task


@dataclass(frozen=True)
class EnvRewardConfig:
    pass


class EnvReward:
    """Marks "keep the env's reward": RL leaves the rewards as the env gives them (bench.stages.rl.train_on_reward)."""

    def reward(self, obs: np.ndarray, acts: np.ndarray | None, next_obs: np.ndarray) -> np.ndarray:
        raise NotImplementedError("the env's reward is not a function of (s, a, s') here; RL keeps it as given")


@register
class EnvRewardControl:
    name = "env-reward"
    needs: frozenset[str] = frozenset()
    returns = "reward"
    config_cls = EnvRewardConfig
    description = "Control: the same RL on the env's true reward, the ceiling of any learned reward at this budget"
    report = ReportInfo("control", order=91, control="ceiling")

    def fit(self, task: Task, cfg: EnvRewardConfig, seed: int, log: RunLog) -> Learned:
        return Learned(reward=EnvReward(), reward_source="env")
