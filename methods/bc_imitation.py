"""Behavioural cloning as the imitation library runs it (`imitation.algorithms.bc.BC`): the reference cross-check
of the `bc` row, on the same demonstrations, protocol and seeds.

Nothing here is the harness's own learner: imitation's policy (`FeedForward32Policy`, two hidden layers of 32 shared
by the action and value heads, observations through a running normalisation), its loss (negative log-likelihood of
the expert's action minus `ent_weight` × entropy, plus `l2_weight` × the squared weights) and its training loop. The
defaults are imitation's tuned settings for seals' Hopper (`benchmarking/example_bc_seals_hopper_best_hp_eval.json`
in its repository), used on every env but Walker2d, where the quick budget takes its tuned seals/Walker2d ones: a reader sees our BC beside imitation's on identical data, and where the two
differ the difference is the learner's, not the data's.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np
import torch

from bench.core.policies import SB3Policy
from methods import register
from methods.base import Learned, ReportInfo, RunLog, Task


@dataclass(frozen=True)
class ImitationBCConfig:
    """imitation's tuned BC for seals/Hopper-v0."""

    batch_size: int = 64
    lr: float = 7.172435323620212e-4
    l2_weight: float = 1.3610189916104634e-6
    ent_weight: float = 1e-3
    """imitation's default."""
    n_epochs: int = 20
    """Passes over the demonstrations."""


def imitation_bc(task: Task, cfg: ImitationBCConfig, seed: int, log: RunLog, observation_space, action_space):
    """imitation's BC trainer with its tuned policy, seeded from `seed`; its loss is logged once an epoch (`loss`,
    the epoch's mean)."""
    from imitation.algorithms import bc
    from imitation.policies.base import FeedForward32Policy, NormalizeFeaturesExtractor
    from imitation.util import logger as imit_logger
    from imitation.util.networks import RunningNorm

    torch.manual_seed(seed)
    policy = FeedForward32Policy(
        observation_space=observation_space, action_space=action_space,
        lr_schedule=lambda _: torch.finfo(torch.float32).max,  # imitation's own guard: BC has its own optimiser
        features_extractor_class=NormalizeFeaturesExtractor,
        features_extractor_kwargs={"normalize_class": RunningNorm})
    trainer = bc.BC(
        observation_space=observation_space, action_space=action_space, rng=np.random.default_rng(seed),
        policy=policy, batch_size=cfg.batch_size, optimizer_kwargs={"lr": cfg.lr}, ent_weight=cfg.ent_weight,
        l2_weight=cfg.l2_weight, device=task.device, custom_logger=imit_logger.configure(format_strs=[]))
    losses = _LossTap(trainer, log)
    return trainer, losses


class _LossTap:
    """Records imitation's BC loss of every batch and logs each epoch's mean (`loss`) and the data size."""

    def __init__(self, trainer, log: RunLog) -> None:
        self.log, self.batch_losses, self.epoch = log, [], 0
        calculate = trainer.loss_calculator

        def recorded(policy, obs, acts):
            metrics = calculate(policy, obs, acts)
            self.batch_losses.append(float(metrics.loss.detach()))
            return metrics

        trainer.loss_calculator = recorded

    def end_epoch(self) -> None:
        if self.batch_losses:
            self.log.log(self.epoch, loss=float(np.mean(self.batch_losses)))
        self.batch_losses.clear()
        self.epoch += 1


@register
class ImitationBC:
    name = "bc-imitation"
    needs = frozenset({"expert_actions"})
    returns = "policy"
    config_cls = ImitationBCConfig
    description = "Cross-check: imitation's own BC (its tuned seals-Hopper settings) on the same demonstrations"
    report = ReportInfo("policy", order=41, ambiguities=(
        "bc-imitation: imitation's `bc.BC` with its tuned seals/Hopper-v0 settings (FeedForward32Policy with a "
        "RunningNorm features extractor, batch 64, lr 7.2e-4, L2 1.4e-6, 20 epochs) on every env; not the paper's BC"))

    def fit(self, task: Task, cfg: ImitationBCConfig, seed: int, log: RunLog) -> Learned:
        from imitation.data import rollout

        observation_space, action_space = task.spec.spaces
        if len(task.demos) < cfg.batch_size:  # imitation refuses a batch larger than the data (a smoke run's few steps)
            cfg = dataclasses.replace(cfg, batch_size=len(task.demos))
            log.metrics["batch_size_used"] = cfg.batch_size
        trainer, losses = imitation_bc(task, cfg, seed, log, observation_space, action_space)
        trainer.set_demonstrations(rollout.flatten_trajectories(task.demos.to_trajectories()))
        trainer.train(n_epochs=cfg.n_epochs, on_epoch_end=losses.end_epoch, progress_bar=False)
        return Learned(policy=SB3Policy(trainer.policy))
