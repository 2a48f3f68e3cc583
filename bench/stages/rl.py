"""RL on a learned reward: SB3 PPO (discrete, paper Table 3) or TD3 (continuous, Table 2) where the env's reward
is replaced by the learned one, evaluated in batches inside a VecEnv wrapper (one forward pass per vector step).

Termination and truncation stay the env's. That matters: on an env that ends episodes early (CartPole, Hopper,
Walker2d, a fallen BipedalWalker) a learned reward that is positive on average pays the agent to survive and one
that is negative pays it to die, whatever it says about the expert — the constant-reward control measures this.
Learning curves record the *true* episode returns (SB3's Monitor sits below the wrapper and sees the env reward).
"""

from __future__ import annotations

import logging
import shutil
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.vec_env import VecEnv, VecEnvWrapper

from bench.core.agents import make_env
from bench.core.envs import AlgoSpec, EnvSpec
from bench.core.policies import SB3Policy
from bench.stages.resumable import checkpoint_every, learn_resumably, resume_or_build
from methods.base import RewardModel, RewardSource, ShapedRewardModel

log = logging.getLogger(__name__)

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


class _TrueReturnCurve(BaseCallback):
    """(env steps, true episode return) for every finished training episode, from SB3's Monitor infos; reports
    progress to `on_progress(done, total)` every 1% of the run."""

    def __init__(
        self, total: int, on_progress: Callable[[int, int], None] | None, points: list[tuple[int, float]]
    ) -> None:
        super().__init__()
        self.points = points
        self.total, self.on_progress, self.every, self.last = total, on_progress, max(total // 100, 1), 0

    def _on_step(self) -> bool:
        for info in self.locals.get("infos", []):
            if "episode" in info:
                self.points.append((self.num_timesteps, float(info["episode"]["r"])))
        if self.on_progress and self.num_timesteps - self.last >= self.every:
            self.last = self.num_timesteps
            self.on_progress(self.num_timesteps, self.total)
        return True


@dataclass
class RLResult:
    policy: SB3Policy
    curve: list[tuple[int, float]]
    env_steps: int
    wall_s: float
    resumed_at: int = 0
    """Env steps done before the last start (0: never interrupted)."""
    refilled_at: list[int] = field(default_factory=list)
    """Resumes that found no replay buffer and refilled it from the policy (see bench.resumable)."""


def train_on_reward(
    spec: EnvSpec, model: RewardModel, timesteps: int, seed: int, tensorboard: str | None = None,
    algo: AlgoSpec | None = None, on_progress: Callable[[int, int], None] | None = None,
    checkpoint: Path | None = None,
) -> RLResult:
    """Train the env's RL algorithm (Tables 2–3, or `algo`) on the learned reward (the env's own when `model` is
    an `AsTrained` view with source "env"); evaluated elsewhere.

    With `checkpoint`, a killed run rerun with the same directory continues from its last checkpoint (the curve
    too; see bench.resumable for what is and is not restored); the directory is emptied once RL is done."""
    algo = algo or spec.rl
    steps = timesteps or algo.timesteps
    env = make_env(spec, algo.n_envs, seed)
    if not (isinstance(model, AsTrained) and model.source == "env"):
        env = LearnedRewardVecEnv(env, model)
    device = "cpu" if algo.algo == "PPO" else "auto"
    resumed = resume_or_build(checkpoint, algo, env, steps, seed, device, tensorboard)
    if resumed.done:
        log.info("resuming RL at %d of %d steps", resumed.done, steps)
    curve = _TrueReturnCurve(steps, on_progress, [tuple(p) for p in resumed.extra.get("curve", [])])
    # A run shorter than `checkpoint_every` (smoke) never reaches a checkpoint: rerun, it gives the same result.
    wall = learn_resumably(resumed, steps, checkpoint, checkpoint_every(steps), callback=curve,
                           extra=lambda: {"curve": curve.points})
    agent = resumed.model
    env.close()
    if checkpoint is not None:
        shutil.rmtree(checkpoint, ignore_errors=True)
    return RLResult(SB3Policy(agent), curve.points, int(agent.num_timesteps), wall, resumed.done, resumed.refilled_at)
