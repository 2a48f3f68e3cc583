"""RL on a learned reward: SB3 PPO (discrete, paper Table 3) or TD3 (continuous, Table 2) in an env whose reward
`bench.stages.reward_env` replaces with the learned one. Learning curves record the *true* episode returns (SB3's
Monitor sits below the wrapper and sees the env reward); a run resumes from its checkpoints.
"""

from __future__ import annotations

import logging
import shutil
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from stable_baselines3.common.callbacks import BaseCallback

from bench.core.agents import make_env
from bench.core.envs import AlgoSpec, EnvSpec
from bench.core.policies import SB3Policy
from bench.stages.resumable import checkpoint_every, learn_resumably, normalized, resume_or_build
from bench.stages.reward_env import AsTrained, LearnedRewardVecEnv, StepTally, TallyingVecEnv
from methods.base import RewardModel

log = logging.getLogger(__name__)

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


def _policy_action(agent) -> Callable:
    """The agent's own (sampled) action at raw observations, through its VecNormalize statistics where it has
    them: the action it would take in the absorbing state, which a state-action reward is evaluated at."""
    def act(obs):
        norm = agent.get_vec_normalize_env()
        return agent.predict(norm.normalize_obs(obs) if norm is not None else obs, deterministic=False)[0]
    return act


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
    inexact_at: list[int] = field(default_factory=list)
    """Resumes that restarted the envs from a reset (see bench.resumable); [] where every resume was exact."""
    tally: StepTally = field(default_factory=StepTally)
    """The training steps, how many were absorbing, and the reward paid on each kind, over every attempt."""


def train_on_reward(
    spec: EnvSpec, model: RewardModel, timesteps: int, seed: int, tensorboard: str | None = None,
    algo: AlgoSpec | None = None, on_progress: Callable[[int, int], None] | None = None,
    checkpoint: Path | None = None,
) -> RLResult:
    """Train the env's RL algorithm (Tables 2–3, or `algo`) on the learned reward (the env's own when `model` is
    an `AsTrained` view with source "env"); evaluated elsewhere.

    With `checkpoint`, a killed run rerun with the same directory continues from its last checkpoint (the curve
    too, and, where `bench.core.snapshot` can capture them, the envs mid-episode and the RNGs: see bench.resumable);
    the directory is emptied once RL is done."""
    algo = algo or spec.rl
    steps = timesteps or algo.timesteps
    gamma = algo.hyperparams.get("gamma", 0.99)  # SB3's default for PPO and TD3
    env = make_env(spec, algo.n_envs, seed, for_rl=True)
    learned: LearnedRewardVecEnv | None = None
    if not (isinstance(model, AsTrained) and model.source == "env"):
        # The true reward needs no bootstrap: it pays 0 in the absorbing state.
        env = learned = LearnedRewardVecEnv(env, model, bootstrap_gamma=gamma if spec.bootstraps_absorbing else None)
    env = counted = TallyingVecEnv(env, StepTally())
    if algo.normalize:  # above the learned reward, which sees raw observations, as the true reward does
        # A bootstrapped absorbing value is ~1/(1 − γ) steps' reward in one: SB3's clip of a scaled reward at 10
        # would cut it, and a constant +1 would again pay for not falling. Unclipped there, the same elsewhere.
        env = normalized(env, checkpoint, gamma=gamma, clip_reward=np.inf if spec.bootstraps_absorbing else 10.0)
    device = "cpu" if algo.algo == "PPO" else "auto"
    resumed = resume_or_build(checkpoint, algo, env, steps, seed, device, tensorboard)
    if learned is not None and learned.bootstrap_gamma is not None:
        learned.absorbing_action = _policy_action(resumed.model)
    if resumed.done:
        log.info("resuming RL at %d of %d steps", resumed.done, steps)
    curve = _TrueReturnCurve(steps, on_progress, [tuple(p) for p in resumed.extra.get("curve", [])])
    # A checkpoint written before the tally existed has none: the tally then covers the steps since (its `steps`).
    counted.tally = StepTally(**resumed.extra.get("tally", {}))
    # A run shorter than `checkpoint_every` (smoke) never reaches a checkpoint: rerun, it gives the same result.
    wall = learn_resumably(resumed, steps, checkpoint, checkpoint_every(steps), callback=curve,
                           extra=lambda: {"curve": curve.points, "tally": counted.tally.to_dict()})
    agent = resumed.model
    env.close()
    if checkpoint is not None:
        shutil.rmtree(checkpoint, ignore_errors=True)
    if (norm := agent.get_vec_normalize_env()) is not None:
        norm.training = False  # the statistics stay as training left them
    policy = SB3Policy(agent, norm.normalize_obs if norm is not None else None)
    return RLResult(policy, curve.points, int(agent.num_timesteps), wall, resumed.done, refilled_at=resumed.refilled_at,
                    inexact_at=resumed.inexact_at, tally=counted.tally)
