"""What RL sees in place of the env's reward: the quantity a learned reward model gives RL (`learned_reward`, by
reward source), a VecEnv wrapper that puts it in every step (one batched forward pass per vector step), and one
that tallies what RL was paid on live and on absorbing steps (`StepTally`).

Termination and truncation stay the env's. Where the spec bootstraps the absorbing state (`EnvSpec.
bootstraps_absorbing`: Hopper and Walker2d under `fixed`), a terminating step's reward also carries the absorbing
state's discounted value, γ·r(s_T, a, s_T)/(1 − γ), so that RL optimises what it would in the absorbing
fixed-horizon env; elsewhere that matters: on an env that ends episodes early (CartPole, Hopper,
Walker2d, a fallen BipedalWalker, under the `paper` protocol) a learned reward that is positive on average pays the
agent to survive and one that is negative pays it to die, whatever it says about the expert — the constant-reward
control measures this.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import asdict, dataclass

import numpy as np
from stable_baselines3.common.vec_env import VecEnv

from bench.core.rollout import TransitionVecEnv, absorbing, terminated, true_next_obs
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


ABSORBING_VALUE = "absorbing_value"
"""The info entry of a terminating step that holds the bootstrapped value added to its reward."""


class LearnedRewardVecEnv(TransitionVecEnv):
    """Replaces rewards with `model.reward(s_t, a_t, s_{t+1})`, one batched call per step.

    At an episode end s_{t+1} is the true final observation (SB3 puts the reset observation in `obs`).

    With `bootstrap_gamma`, a step that terminates at s_T is also paid the absorbing state's value from the next
    step on: Σ_{k≥1} γ^k r(s_T, a, s_T) = γ r(s_T, a, s_T)/(1 − γ), the discounted tail of the absorbing env, whose
    every later step is (s_T, a, s_T). `absorbing_action(obs)` gives a: the policy's own action at s_T (what it
    would take in the absorbing state; set by the RL stage once the agent exists); without one, the terminating
    step's action. A state-only reward ignores it.
    """

    def __init__(self, venv: VecEnv, model: RewardModel, bootstrap_gamma: float | None = None) -> None:
        super().__init__(venv)
        self.model = model
        self.bootstrap_gamma = bootstrap_gamma
        self.absorbing_action: Callable[[np.ndarray], np.ndarray] | None = None

    def step_wait(self):
        obs, true_rewards, dones, infos = self.venv.step_wait()
        next_obs = true_next_obs(obs, dones, infos)
        rewards = np.asarray(self.model.reward(self.last_obs, self.last_actions, next_obs), dtype=np.float64)
        if self.bootstrap_gamma is not None and (ended := terminated(dones, infos)).any():
            values = self._absorbing_value(next_obs[ended], self.last_actions[ended])
            rewards[ended] += values
            for i, value in zip(np.flatnonzero(ended), values, strict=True):
                infos[i][ABSORBING_VALUE] = float(value)
        for i, info in enumerate(infos):
            info["true_reward"] = float(true_rewards[i])
        self.last_obs = obs
        return obs, rewards.astype(np.float32), dones, infos

    def _absorbing_value(self, final_obs: np.ndarray, final_actions: np.ndarray) -> np.ndarray:
        gamma = self.bootstrap_gamma
        assert gamma is not None and 0 <= gamma < 1
        acts = final_actions if self.absorbing_action is None else np.asarray(self.absorbing_action(final_obs))
        per_step = np.asarray(self.model.reward(final_obs, acts, final_obs), dtype=np.float64)
        return gamma * per_step / (1.0 - gamma)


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
    terminations: int = 0
    """Episodes the env ended itself (a fall): where the absorbing value is bootstrapped, what RL was told about
    the absorbing state instead of stepping through it."""
    absorbing_value_sum: float = 0.0
    """The bootstrapped absorbing values RL was paid (inside `reward_sum_live`): 0 where none is bootstrapped."""

    def to_dict(self) -> dict:
        return asdict(self)


class TallyingVecEnv(TransitionVecEnv):
    """Passes every step through unchanged and adds it to `tally` (s_{t+1} at an episode's end: the true final
    observation). It sits below VecNormalize, so it sees raw states and the reward RL is given before scaling."""

    def __init__(self, venv: VecEnv, tally: StepTally) -> None:
        super().__init__(venv)
        self.tally = tally

    def step_wait(self):
        obs, rewards, dones, infos = self.venv.step_wait()
        next_obs = true_next_obs(obs, dones, infos)
        stuck = absorbing(self.last_obs, next_obs)
        t = self.tally
        t.steps += len(stuck)
        t.absorbing_steps += int(stuck.sum())
        t.reward_sum_absorbing += float(np.sum(rewards[stuck], dtype=np.float64))
        t.reward_sum_live += float(np.sum(rewards[~stuck], dtype=np.float64))
        t.terminations += int(terminated(dones, infos).sum())
        t.absorbing_value_sum += float(sum(info.get(ABSORBING_VALUE, 0.0) for info in infos))
        self.last_obs = obs
        return obs, rewards, dones, infos
