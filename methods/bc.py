"""Behavioural cloning, as in the paper's Appendix B.3.

Supervised learning on expert (s, a) pairs with the Table 4 network:
- discrete actions: softmax cross-entropy (Eq. 26), evaluated with the argmax policy (Eq. 27);
- continuous actions: squared loss (Eq. 28), the output clipped to the action bounds at evaluation.
"The other settings of the network were the same as those of IRL": width, dropout (0, 0.7, 0.7, 0), leaky
ReLU, 1000 epochs × 100 steps, batch 1024. The paper gives no learning rate for BC; we take f's (4e-5).
"""

from __future__ import annotations

from dataclasses import dataclass

import gymnasium as gym
import numpy as np
import torch
import torch.nn.functional as F

from methods import register
from methods.base import Learned, ReportInfo, RunLog, Task
from methods.nets import PAPER_DROPOUT, descend, table4_mlp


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


class BCPolicy:
    def __init__(self, net: torch.nn.Module, action_space: gym.Space, device: torch.device) -> None:
        self.net, self.space, self.device = net.eval(), action_space, device

    @torch.no_grad()
    def act(self, obs: np.ndarray) -> np.ndarray:
        out = self.net(torch.as_tensor(np.asarray(obs), dtype=torch.float32, device=self.device)).cpu().numpy()
        if isinstance(self.space, gym.spaces.Discrete):
            return out.argmax(axis=1) + self.space.start  # Eq. 27
        return np.clip(out, self.space.low, self.space.high)


@register
class BehaviouralCloning:
    name = "bc"
    needs = frozenset({"expert_actions"})
    returns = "policy"
    config_cls = BCConfig
    description = "Behavioural cloning (paper App. B.3): supervised (s, a) regression / classification"
    report = ReportInfo("policy", order=40, paper_row="Behavioral cloning")

    def fit(self, task: Task, cfg: BCConfig, seed: int, log: RunLog) -> Learned:
        space = task.spec.spaces[1]
        discrete = isinstance(space, gym.spaces.Discrete)
        dev = task.device
        torch.manual_seed(seed)
        gen = torch.Generator(device=dev).manual_seed(seed)
        obs = torch.as_tensor(task.demos.obs, dtype=torch.float32, device=dev)
        if discrete:
            acts = torch.as_tensor(task.demos.acts - space.start, dtype=torch.long, device=dev)
            n_out = int(space.n)
        else:
            acts = torch.as_tensor(task.demos.acts, dtype=torch.float32, device=dev)
            n_out = int(np.prod(space.shape))
        net = table4_mlp(obs.shape[1], n_out, cfg.hidden, cfg.dropout).to(dev)
        opt = torch.optim.Adam(net.parameters(), lr=cfg.lr)
        net.train()
        for epoch in range(cfg.epochs):
            total = 0.0
            for _ in range(cfg.steps_per_epoch):
                idx = torch.randint(len(obs), (cfg.batch_size,), generator=gen, device=dev)
                out = net(obs[idx])
                if discrete:
                    loss = F.cross_entropy(out, acts[idx])  # Eq. 26
                else:
                    loss = ((out - acts[idx]) ** 2).sum(dim=1).mean()  # Eq. 28
                descend(opt, loss)
                total += loss.item()
            log.log(epoch, loss=total / cfg.steps_per_epoch)
        return Learned(policy=BCPolicy(net, space, dev))
