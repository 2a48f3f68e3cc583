"""DAgger (Ross, Gordon & Bagnell, AISTATS 2011): imitation's `SimpleDAggerTrainer` with the harness's expert as the
oracle and the `bc` row's learner.

The learner starts as the `bc` row's BC (the same network, settings and seed, trained on the demonstrations). Each
round, imitation's trainer rolls out a mixture — the expert's action with probability β, the learner's otherwise (β
from `LinearBetaSchedule(rampdown_rounds)`, 1 in round 0) — and labels every visited state with the expert's action;
the learner then trains on everything aggregated so far (the demonstrations included) for `epochs_per_round` passes.
The oracle is queried on the learner's own states, so DAgger sees more than any method that only has the
demonstrations: the report marks its row as such. Env steps are counted in the cost table like GAIL's.
"""

from __future__ import annotations

import math
import shutil
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from stable_baselines3.common.policies import BasePolicy

from bench.core.agents import make_env
from bench.core.policies import Policy
from methods import register
from methods.base import Learned, ReportInfo, RunLog, Task
from methods.bc import BCConfig, BCLearner, fit_bc


@dataclass(frozen=True)
class DAggerConfig(BCConfig):
    """The BC fields are the `bc` row's (the warm start and the learner of every round); the rest imitation's."""

    total_timesteps: int = 20_000
    """Env steps of the rounds' rollouts (imitation's `SimpleDAggerTrainer.train`; it finishes the last round)."""
    rampdown_rounds: int = 15
    """β falls linearly from 1 to 0 over this many rounds (imitation's default `LinearBetaSchedule(15)`)."""
    rollout_round_min_episodes: int = 3
    rollout_round_min_timesteps: int = 500
    epochs_per_round: int = 4
    """Passes over the aggregated data after each round (imitation's `DAggerTrainer.DEFAULT_N_EPOCHS`)."""


class ExpertOracle(BasePolicy):
    """The harness's expert behind SB3's policy interface, which imitation's trainer queries (`predict`)."""

    def __init__(self, expert: Policy, observation_space, action_space) -> None:
        super().__init__(observation_space, action_space)
        self.expert = expert

    def predict(self, observation, state=None, episode_start=None, deterministic=False):
        return np.asarray(self.expert.act(np.asarray(observation))), None

    def _predict(self, observation, deterministic=False):  # predict above answers for it
        raise NotImplementedError


class _Predictor:
    """The learner's policy as imitation's collector calls it: predict(obs) → (actions, state)."""

    def __init__(self, learner: BCLearner) -> None:
        self.learner = learner

    def predict(self, obs, *args, **kwargs):
        return self.learner.policy().act(np.asarray(obs)), None


class BCTrainerForDAgger:
    """What imitation's `DAggerTrainer` asks of its BC trainer, answered by the `bc` row's learner: the aggregated
    transitions come in as a DataLoader (`set_demonstrations`), and `train(n_epochs)` is that many passes over them in
    the learner's batches."""

    def __init__(self, learner: BCLearner, observation_space, action_space, log: RunLog) -> None:
        self.learner, self.observation_space, self.action_space, self.log = learner, observation_space, action_space, log
        self.batch_size = learner.cfg.batch_size
        self.policy = _Predictor(learner)
        self.logger = None  # imitation sets its own
        self.obs: np.ndarray | None = None
        self.acts: np.ndarray | None = None
        self.rounds = 0

    def set_demonstrations(self, loader) -> None:
        transitions = loader.dataset
        self.obs, self.acts = np.asarray(transitions.obs), np.asarray(transitions.acts)

    def train(self, n_epochs: int = 1, **_) -> None:
        steps = math.ceil(n_epochs * len(self.obs) / self.batch_size)
        loss = self.learner.train(self.obs, self.acts, steps)
        self.log.log(self.rounds, dagger_loss=loss, dagger_dataset=len(self.obs))
        self.rounds += 1


def fresh_scratch(task: Task) -> Path:
    """imitation's DAgger scratch directory, emptied: its trainer aggregates every file it finds under a round's
    directory, so the rounds a killed run left there would join a rerun's data (DAgger here does not resume)."""
    scratch = task.workdir / "dagger"
    shutil.rmtree(scratch, ignore_errors=True)
    return scratch


def train_dagger(task: Task, cfg: DAggerConfig, seed: int, log: RunLog) -> tuple[BCLearner, BCTrainerForDAgger]:
    from imitation.algorithms.dagger import LinearBetaSchedule, SimpleDAggerTrainer

    learner = fit_bc(task, cfg, seed, log)  # the bc row's BC, to the step
    venv = make_env(task.spec, 1, seed)
    bc_trainer = BCTrainerForDAgger(learner, venv.observation_space, venv.action_space, log)
    trainer = SimpleDAggerTrainer(
        venv=venv, scratch_dir=fresh_scratch(task), rng=np.random.default_rng(seed),
        expert_policy=ExpertOracle(task.expert, venv.observation_space, venv.action_space),
        expert_trajs=task.demos.to_trajectories(), beta_schedule=LinearBetaSchedule(cfg.rampdown_rounds),
        bc_trainer=bc_trainer,
    )
    trainer.train(cfg.total_timesteps, rollout_round_min_episodes=cfg.rollout_round_min_episodes,
                  rollout_round_min_timesteps=cfg.rollout_round_min_timesteps,
                  bc_train_kwargs={"n_epochs": cfg.epochs_per_round})
    log.env_steps = len(bc_trainer.obs) - len(task.demos)  # the rounds' rollouts; the rest are the demonstrations
    log.metrics["dagger_rounds"] = bc_trainer.rounds
    venv.close()
    return learner, bc_trainer


@register
class DAgger:
    name = "dagger"
    needs = frozenset({"expert_actions", "env", "expert_policy"})
    returns = "policy"
    config_cls = DAggerConfig
    description = "DAgger (imitation's SimpleDAggerTrainer): the bc row's BC, retrained on expert labels of its own states"
    report = ReportInfo("policy", order=42, queries_expert=True, ambiguities=(
        "DAgger: the learner is the `bc` row's network and loss (not imitation's default BC policy), warm-started "
        "by the `bc` row's training; `epochs_per_round` passes over the aggregated data after each round, in the "
        "bc row's batches; β, the rounds' sizes and the expert's deterministic labels are imitation's defaults"))

    def fit(self, task: Task, cfg: DAggerConfig, seed: int, log: RunLog) -> Learned:
        learner, _ = train_dagger(task, cfg, seed, log)
        return Learned(policy=learner.policy())
