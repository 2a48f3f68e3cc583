"""DAgger as the imitation library runs it: `SimpleDAggerTrainer` around imitation's own BC, the reference
cross-check of the `dagger` row (same demonstrations, oracle, protocol and seeds).

The defaults are imitation's tuned settings for seals' Hopper (`benchmarking/example_dagger_seals_hopper_best_hp_eval.json`
in its repository), used on every env but Walker2d (the quick budget takes its seals/Walker2d ones there: 5 epochs
a round, at least 5 episodes): 1e5 env steps, at least 10 episodes a round, β decaying as 0.7^round
(`ExponentialBetaSchedule`), and after each round one pass over all the data aggregated so far (the demonstrations
included) of imitation's BC with its tuned policy (`methods.bc_imitation`) at batch 16, lr 1e-3, L2 1e-4.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from bench.core.agents import make_env
from bench.core.policies import SB3Policy
from methods import register
from methods.base import Learned, ReportInfo, RunLog, Task
from methods.bc_imitation import ImitationBCConfig, imitation_bc
from methods.dagger import ExpertOracle, fresh_scratch


@dataclass(frozen=True)
class ImitationDAggerConfig(ImitationBCConfig):
    """imitation's tuned DAgger for seals/Hopper-v0 (its BC fields are that config's `bc`)."""

    batch_size: int = 16
    lr: float = 1e-3
    l2_weight: float = 1e-4
    n_epochs: int = 1
    """Passes over the aggregated data after each round."""
    total_timesteps: int = 100_000
    rollout_round_min_episodes: int = 10
    rollout_round_min_timesteps: int = 500
    beta_decay: float = 0.7
    """β (the expert's share of the executed actions) in round k is beta_decay^k."""


@register
class ImitationDAgger:
    name = "dagger-imitation"
    needs = frozenset({"expert_actions", "env", "expert_policy"})
    returns = "policy"
    config_cls = ImitationDAggerConfig
    description = "Cross-check: imitation's own DAgger and BC (its tuned seals-Hopper settings), the harness's oracle"
    report = ReportInfo("policy", order=43, queries_expert=True, ambiguities=(
        "dagger-imitation: imitation's `SimpleDAggerTrainer` with its own BC and tuned seals/Hopper-v0 settings "
        "(1e5 env steps, ≥ 10 episodes a round, β = 0.7^round, one pass a round at batch 16) on every env"))

    def fit(self, task: Task, cfg: ImitationDAggerConfig, seed: int, log: RunLog) -> Learned:
        from imitation.algorithms.dagger import ExponentialBetaSchedule, SimpleDAggerTrainer

        venv = make_env(task.spec, 1, seed)
        bc_trainer, losses = imitation_bc(task, cfg, seed, log, venv.observation_space, venv.action_space)
        trainer = SimpleDAggerTrainer(
            venv=venv, scratch_dir=fresh_scratch(task), rng=np.random.default_rng(seed),
            expert_policy=ExpertOracle(task.expert, venv.observation_space, venv.action_space),
            expert_trajs=task.demos.to_trajectories(), beta_schedule=ExponentialBetaSchedule(cfg.beta_decay),
            bc_trainer=bc_trainer)
        trainer.train(cfg.total_timesteps, rollout_round_min_episodes=cfg.rollout_round_min_episodes,
                      rollout_round_min_timesteps=cfg.rollout_round_min_timesteps,
                      bc_train_kwargs={"n_epochs": cfg.n_epochs, "on_epoch_end": losses.end_epoch,
                                       "log_rollouts_venv": None, "progress_bar": False})
        log.env_steps = sum(len(t) for t in trainer._all_demos) - len(task.demos)  # the rounds' rollouts
        log.metrics["dagger_rounds"] = trainer.round_num
        venv.close()
        return Learned(policy=SB3Policy(bc_trainer.policy))
