"""The survival-bias control: a constant reward, trained on with the same RL as the IRL methods.

On an env that ends episodes early, a constant +1 pays the agent for staying alive and nothing else; whatever
score it reaches is what a learned reward gets for free from the env's termination (Kostrikov et al. 2019 on
GAIL's implicit survival bonus). It uses no demonstrations at all.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from methods import register
from methods.base import Learned, ReportInfo, RunLog, Task


@dataclass(frozen=True)
class ConstantConfig:
    value: float = 1.0
    """The reward of every step (+1: survival bonus; −1: a reward that pays for ending the episode)."""


class ConstantReward:
    def __init__(self, value: float) -> None:
        self.value = value

    def reward(self, obs: np.ndarray, acts: np.ndarray | None, next_obs: np.ndarray) -> np.ndarray:
        return np.full(len(obs), self.value)


@register
class Constant:
    name = "constant"
    needs: frozenset[str] = frozenset()
    returns = "reward"
    config_cls = ConstantConfig
    description = "Control: constant reward (+1) with the same RL, measures the survival bias of early termination"
    report = ReportInfo("control", order=90, control="survival")

    def fit(self, task: Task, cfg: ConstantConfig, seed: int, log: RunLog) -> Learned:
        return Learned(reward=ConstantReward(cfg.value))
