"""What RL sees in place of the env's reward: the quantity a learned reward model gives RL (`learned_reward`, by
reward source), and a VecEnv wrapper that puts it in every step (one batched forward pass per vector step).

Termination and truncation stay the env's. That matters: on an env that ends episodes early (CartPole, Hopper,
Walker2d, a fallen BipedalWalker, under the `paper` protocol) a learned reward that is positive on average pays the
agent to survive and one that is negative pays it to die, whatever it says about the expert — the constant-reward
control measures this.
"""

from __future__ import annotations

import numpy as np
from stable_baselines3.common.vec_env import VecEnv, VecEnvWrapper

from methods.base import RewardModel, RewardSource, ShapedRewardModel


def learned_reward(
    model: RewardModel, source: RewardSource, obs: np.ndarray, acts: np.ndarray, next_obs: np.ndarray
) -> np.ndarray:
    """The quantity RL trains on. "r": r̃(s_t) (the paper's reward); "shaped": r̃(s) + γṼ(s') − Ṽ(s);
    "logit": f(s) + r̃(s) + γṼ(s') − Ṽ(s), the log density ratio of Eq. (16) (AIRL's choice of reward)."""
    if source == "r":
        return model.reward(obs, acts, next_obs)
    if source == "env":
        raise ValueError("the env's own reward comes from the env, not from a model")
    assert isinstance(model, ShapedRewardModel), "checked by methods.base.Learned when fit returned"
    if source == "shaped":
        return model.shaped(obs, acts, next_obs)
    return model.shaped(obs, acts, next_obs) + model.state_score(obs)


class AsTrained:
    """A reward model seen as RL sees it: `reward` is `learned_reward(model, source, ...)`; other attributes
    (f's `state_score`, `value`) are the model's. Diagnostics and reward maps use this view too."""

    def __init__(self, model: RewardModel, source: RewardSource = "r") -> None:
        self.model, self.source = model, source

    def reward(self, obs: np.ndarray, acts: np.ndarray, next_obs: np.ndarray) -> np.ndarray:
        return learned_reward(self.model, self.source, obs, acts, next_obs)

    def __getattr__(self, name: str):
        return getattr(self.model, name)


class LearnedRewardVecEnv(VecEnvWrapper):
    """Replaces rewards with `model.reward(s_t, a_t, s_{t+1})`, one batched call per step.

    At an episode end s_{t+1} is the true final observation (SB3 puts the reset observation in `obs`).
    """

    def __init__(self, venv: VecEnv, model: RewardModel) -> None:
        super().__init__(venv)
        self.model = model
        self.last_obs: np.ndarray | None = None
        self.last_actions: np.ndarray | None = None

    def reset(self) -> np.ndarray:
        self.last_obs = self.venv.reset()
        return self.last_obs

    def step_async(self, actions: np.ndarray) -> None:
        self.last_actions = np.asarray(actions)
        self.venv.step_async(actions)

    def step_wait(self):
        obs, true_rewards, dones, infos = self.venv.step_wait()
        next_obs = obs.copy()
        for i, done in enumerate(dones):
            if done and "terminal_observation" in infos[i]:
                next_obs[i] = infos[i]["terminal_observation"]
        rewards = np.asarray(self.model.reward(self.last_obs, self.last_actions, next_obs), dtype=np.float32)
        for i, info in enumerate(infos):
            info["true_reward"] = float(true_rewards[i])
        self.last_obs = obs
        return obs, rewards, dones, infos
