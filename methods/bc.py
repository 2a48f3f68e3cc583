"""Behavioural cloning, as in the paper's Appendix B.3.

Supervised learning on expert (s, a) pairs with the Table 4 network:
- discrete actions: softmax cross-entropy (Eq. 26), evaluated with the argmax policy (Eq. 27);
- continuous actions: squared loss (Eq. 28), the output clipped to the action bounds at evaluation.
"The other settings of the network were the same as those of IRL": width, dropout (0, 0.7, 0.7, 0), leaky
ReLU, 1000 epochs × 100 steps, batch 1024. The paper gives no learning rate for BC; we take f's (4e-5).

`normalize_obs` (off in the paper's config) puts the demonstrations' per-dimension standardisation in front of the
network, as imitation's BC does through its policy's features extractor: MuJoCo's state dimensions differ in spread
by ~600× (Hopper: 0.01 to 6.1), and an unnormalised network at a few thousand steps fits the wide ones only.
"""

from __future__ import annotations

from dataclasses import dataclass

import gymnasium as gym
import numpy as np
import torch
import torch.nn.functional as F

from bench.core.config import option_added_later
from methods import register
from methods.base import Learned, ReportInfo, RunLog, Task
from methods.nets import PAPER_DROPOUT, Standardise, descend, table4_mlp


@dataclass(frozen=True)
class BCConfig:
    hidden: int = 1024
    """Width of the three hidden layers (Table 4)."""
    dropout: tuple[float, ...] = PAPER_DROPOUT
    """Drop probability after each of the 4 layers (Table 4, the discriminator's)."""
    lr: float = 4e-5
    """Adam learning rate; not given for BC in the paper, f's rate from Table 4."""
    epochs: int = 1000
    steps_per_epoch: int = 100
    batch_size: int = 1024
    normalize_obs: bool = option_added_later(False)
    """Standardise observations by the demonstrations' mean and std inside the policy (imitation's BC does; the
    paper does not say)."""


class BCPolicy:
    def __init__(self, net: torch.nn.Module, action_space: gym.Space, device: torch.device) -> None:
        self.net, self.space, self.device = net.eval(), action_space, device

    @torch.no_grad()
    def act(self, obs: np.ndarray) -> np.ndarray:
        out = self.net(torch.as_tensor(np.asarray(obs), dtype=torch.float32, device=self.device)).cpu().numpy()
        if isinstance(self.space, gym.spaces.Discrete):
            return out.argmax(axis=1) + self.space.start  # Eq. 27
        return np.clip(out, self.space.low, self.space.high)


class BCLearner:
    """The Table 4 network and its optimiser, trained on (s, a) pairs a batch at a time: the `bc` row's learner, and
    DAgger's, which goes on training it on the data it aggregates."""

    def __init__(self, demo_obs: np.ndarray, space: gym.Space, cfg: BCConfig, seed: int, device: torch.device) -> None:
        """`demo_obs`: the demonstrations' observations, which fix the input size and, with `normalize_obs`, the
        standardisation (kept for every later batch: DAgger's rounds train through the same one)."""
        self.space, self.cfg, self.device = space, cfg, device
        self.discrete = isinstance(space, gym.spaces.Discrete)
        torch.manual_seed(seed)
        self.gen = torch.Generator(device=device).manual_seed(seed)
        n_out = int(space.n) if self.discrete else int(np.prod(space.shape))
        net = table4_mlp(demo_obs.shape[1], n_out, cfg.hidden, cfg.dropout)
        self.net = (torch.nn.Sequential(Standardise.of(np.asarray(demo_obs, dtype=np.float64)), net)
                    if cfg.normalize_obs else net).to(device)
        self.opt = torch.optim.Adam(self.net.parameters(), lr=cfg.lr)

    def train(self, obs: np.ndarray, acts: np.ndarray, steps: int) -> float:
        """`steps` Adam steps on batches drawn with replacement; the mean loss."""
        o = torch.tensor(np.asarray(obs), dtype=torch.float32, device=self.device)  # a copy: imitation's are read-only
        if self.discrete:
            a = torch.as_tensor(np.asarray(acts).reshape(-1) - self.space.start, dtype=torch.long, device=self.device)
        else:
            a = torch.as_tensor(acts, dtype=torch.float32, device=self.device)
        self.net.train()
        total = 0.0
        for _ in range(steps):
            idx = torch.randint(len(o), (self.cfg.batch_size,), generator=self.gen, device=self.device)
            out = self.net(o[idx])
            loss = (F.cross_entropy(out, a[idx]) if self.discrete  # Eq. 26
                    else ((out - a[idx]) ** 2).sum(dim=1).mean())  # Eq. 28
            descend(self.opt, loss)
            total += loss.item()
        return total / max(steps, 1)

    def policy(self) -> BCPolicy:
        return BCPolicy(self.net, self.space, self.device)


def fit_bc(task: Task, cfg: BCConfig, seed: int, log: RunLog) -> BCLearner:
    """BC on the demonstrations: `epochs` × `steps_per_epoch` steps, the loss logged per epoch."""
    learner = BCLearner(task.demos.obs, task.spec.spaces[1], cfg, seed, task.device)
    for epoch in range(cfg.epochs):
        log.log(epoch, loss=learner.train(task.demos.obs, task.demos.acts, cfg.steps_per_epoch))
    return learner


@register
class BehaviouralCloning:
    name = "bc"
    needs = frozenset({"expert_actions"})
    returns = "policy"
    config_cls = BCConfig
    description = "Behavioural cloning (paper App. B.3): supervised (s, a) regression / classification"
    report = ReportInfo("policy", order=40, paper_row="Behavioral cloning")

    def fit(self, task: Task, cfg: BCConfig, seed: int, log: RunLog) -> Learned:
        return Learned(policy=fit_bc(task, cfg, seed, log).policy())
