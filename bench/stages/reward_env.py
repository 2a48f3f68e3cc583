"""What RL sees in place of the env's reward: the quantity a learned reward model gives RL (`learned_reward`, by
reward source), a VecEnv wrapper that puts it in every step (one batched forward pass per vector step), and one
that tallies what RL was paid on live and on absorbing steps (`StepTally`).

Termination and truncation stay the env's. That matters: on an env that ends episodes early (CartPole, Hopper,
Walker2d, a fallen BipedalWalker, under the `paper` protocol) a learned reward that is positive on average pays the
agent to survive and one that is negative pays it to die, whatever it says about the expert — the constant-reward
control measures this.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np
from stable_baselines3.common.vec_env import VecEnv, VecEnvWrapper

from bench.core.rollout import absorbing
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


def _true_next_obs(obs: np.ndarray, dones: np.ndarray, infos: list[dict]) -> np.ndarray:
    """s_{t+1} of each env's step: at an episode's end SB3 puts the reset observation in `obs` and the true final
    one in the info."""
    next_obs = obs.copy()
    for i, done in enumerate(dones):
        if done and "terminal_observation" in infos[i]:
            next_obs[i] = infos[i]["terminal_observation"]
    return next_obs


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
        next_obs = _true_next_obs(obs, dones, infos)
        rewards = np.asarray(self.model.reward(self.last_obs, self.last_actions, next_obs), dtype=np.float32)
        for i, info in enumerate(infos):
            info["true_reward"] = float(true_rewards[i])
        self.last_obs = obs
        return obs, rewards, dones, infos


@dataclass
class StepTally:
    """What RL's training steps were and what it was paid on them: all steps, those in an absorbing state
    (`bench.core.rollout.absorbing`: under `fixed`, a BipedalWalker after its fall or the track's end), and the
    reward RL was given (learned, or the env's) summed over each kind. A learner that falls early under `fixed`
    spends most of its samples absorbing, where a reward that pays only near the data pays ~0."""

    steps: int = 0
    absorbing_steps: int = 0
    reward_sum_live: float = 0.0
    reward_sum_absorbing: float = 0.0

    def to_dict(self) -> dict:
        return asdict(self)


class TallyingVecEnv(VecEnvWrapper):
    """Passes every step through unchanged and adds it to `tally` (s_{t+1} at an episode's end: the true final
    observation). It sits below VecNormalize, so it sees raw states and the reward RL is given before scaling."""

    def __init__(self, venv: VecEnv, tally: StepTally) -> None:
        super().__init__(venv)
        self.tally = tally
        self.last_obs: np.ndarray | None = None

    def reset(self) -> np.ndarray:
        self.last_obs = self.venv.reset()
        return self.last_obs

    def step_wait(self):
        obs, rewards, dones, infos = self.venv.step_wait()
        next_obs = _true_next_obs(obs, dones, infos)
        stuck = absorbing(self.last_obs, next_obs)
        t = self.tally
        t.steps += len(stuck)
        t.absorbing_steps += int(stuck.sum())
        t.reward_sum_absorbing += float(np.sum(rewards[stuck], dtype=np.float64))
        t.reward_sum_live += float(np.sum(rewards[~stuck], dtype=np.float64))
        self.last_obs = obs
        return obs, rewards, dones, infos
