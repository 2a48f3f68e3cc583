"""The data-bound control: the true reward, regressed on exactly the states the reward learners are given.

A state-only network of SOLO-IRL's r̃ shape (Table 4: three hidden layers of `hidden`, leaky ReLU) fitted by least
squares to the reward the env paid on each transition of the demonstrations and of the baseline (random-policy)
trajectories, the same states and counts every reward learner gets; then the same RL, protocol and absorbing
treatment as any learned reward. Its score bounds what a reward learned from that data by a model of that size can
reach: where it fails, the data (its coverage of the states RL visits) is short, not the method.

The target is what the env pays per transition, r(s, a, s′), while the input is s alone (as r̃'s): on MuJoCo the
forward term reads the torso's displacement over the step and the control cost the action, so s explains only part
of it. `fit` measures how much first, the variance explained (R²) on held-out episodes of a fit to the others (the
record's metric `r2_held_out`), then fits on every episode.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from bench.core.demos import Demonstrations
from methods.base import Learned, ReportInfo, RunLog, SavedReward, Task
from methods.nets import LEAKY_SLOPE, Standardise, descend, table4_mlp


@dataclass(frozen=True)
class RewardRegressionConfig:
    hidden: int = 1024
    """Width of the three hidden layers: SOLO-IRL's r̃ (Table 4); the budgets set it as they set SOLO-IRL's."""
    steps: int = 3000
    batch_size: int = 1024
    lr: float = 1e-3
    normalize_obs: bool = True
    """Standardise the states by their mean and std inside the network (the dimensions' spreads differ ~1000×)."""
    held_out_share: float = 0.2
    """The share of each set's episodes (the last ones) held out to measure R² before the fit on all of them."""


class RegressedReward(SavedReward):
    """r(s): the regression's prediction of the true reward from the state alone."""

    def __init__(self, net: torch.nn.Module, device: torch.device) -> None:
        self.net, self.device = net.eval(), device

    def reward(self, obs: np.ndarray, acts: np.ndarray | None, next_obs: np.ndarray) -> np.ndarray:
        with torch.no_grad():
            x = torch.as_tensor(np.ascontiguousarray(obs), dtype=torch.float32, device=self.device)
            return self.net(x).squeeze(-1).double().cpu().numpy()


def regress(obs: np.ndarray, target: np.ndarray, cfg: RewardRegressionConfig, seed: int, device: torch.device,
            log: RunLog | None = None) -> torch.nn.Module:
    """A Table 4 network fitted to `target` from `obs` by Adam on the mean squared error, minibatches drawn uniformly."""
    torch.manual_seed(seed)
    net = table4_mlp(obs.shape[1], 1, cfg.hidden, slope=LEAKY_SLOPE)
    if cfg.normalize_obs:
        net = torch.nn.Sequential(Standardise.of(obs), net)
    net = net.to(device)
    x = torch.as_tensor(obs, dtype=torch.float32, device=device)
    y = torch.as_tensor(target, dtype=torch.float32, device=device)
    opt = torch.optim.Adam(net.parameters(), lr=cfg.lr)
    gen = torch.Generator(device=device).manual_seed(seed)
    for step in range(cfg.steps):
        idx = torch.randint(len(x), (cfg.batch_size,), generator=gen, device=device)
        loss = torch.mean((net(x[idx]).squeeze(-1) - y[idx]) ** 2)
        descend(opt, loss)
        if log is not None and step % 100 == 0:
            log.log(step, regression_mse=loss.item())
    return net.eval()


def _split(d: Demonstrations, share: float) -> tuple[np.ndarray, np.ndarray]:
    """Which transitions belong to the first (1 − share) of the episodes (True) and which to the rest."""
    keep = max(1, int(round(d.n_episodes * (1 - share)))) if d.n_episodes > 1 else 1
    first = np.repeat(np.arange(d.n_episodes) < keep, d.episode_lengths)
    return first, ~first


def r_squared(pred: np.ndarray, target: np.ndarray) -> float:
    """The share of the target's variance the prediction explains (1 − SSE / SST; 0 for the mean, < 0 for worse)."""
    return float(1 - np.sum((pred - target) ** 2) / np.sum((target - target.mean()) ** 2))


class RewardRegression:
    """Not registered yet: `@register` and its `BUILTIN_MODULES` entry land with its committed quick records, so
    that `bench run --methods all` over the committed results finds every job finished."""

    name = "reward-regression"
    needs = frozenset({"expert_states", "baseline"})
    returns = "reward"
    config_cls = RewardRegressionConfig
    description = "Control: the true reward regressed on the learners' own states, the bound of what that data allows"
    report = ReportInfo("control", order=92, control="data-bound")

    def fit(self, task: Task, cfg: RewardRegressionConfig, seed: int, log: RunLog) -> Learned:
        sets = [task.demos, *([task.baseline] if task.baseline is not None else [])]
        obs = np.concatenate([d.obs for d in sets]).astype(np.float32)
        target = np.concatenate([d.rewards for d in sets]).astype(np.float32)
        splits = [_split(d, cfg.held_out_share) for d in sets]
        train, held = (np.concatenate([s[i] for s in splits]) for i in (0, 1))
        if held.any() and train.any():
            probe = RegressedReward(regress(obs[train], target[train], cfg, seed, task.device), task.device)
            pred = probe.reward(obs[held], None, obs[held])
            log.metrics["r2_held_out"] = r_squared(pred, target[held].astype(np.float64))
        net = regress(obs, target, cfg, seed, task.device, log)
        return Learned(reward=RegressedReward(net, task.device))
