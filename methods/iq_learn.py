"""IQ-Learn, offline (Garg et al., NeurIPS 2021, "IQ-Learn: Inverse soft-Q Learning for Imitation"), implemented from
the paper's definitions; its reference code is not used (academic-only licence).

One soft-Q function Q(s, a) stands for both the reward and the policy. For a policy π the soft value is
V^π(s) = E_{a~π}[Q(s, a) − T log π(a|s)] (T the entropy temperature); the inverse soft Bellman operator gives the reward
Q implies, r(s, a) = Q(s, a) − γ E_{s′~P(·|s,a)}[V^π(s′)]. IQ-Learn maximises over Q

    J(π, Q) = E_{ρ_E}[φ(Q(s, a) − γ V^π(s′))] − (1 − γ) E_{ρ_0}[V^π(s_0)],

with φ(x) = x − x²/(4α) for the χ² divergence (the regulariser that bounds the objective). Offline, the initial-state
term is rewritten by telescoping over the expert's own transitions, (1 − γ) E_{ρ_0}[V^π(s_0)] = E_{(s,s′)~ρ_E}[V^π(s) −
γ V^π(s′)], so that only the demonstrations are needed:

    J(Q) = E_{ρ_E}[φ(Q(s, a) − γ V^π(s′))] − E_{ρ_E}[V^π(s) − γ V^π(s′)]                              (offline IQ)

(`iq_loss` is −J on a batch). A terminated s′ is absorbing with value 0; a time limit is not a termination.

- Discrete actions (CartPole): π is Q's softmax, π(a|s) ∝ exp(Q(s, a)/T), so V(s) = T log Σ_a exp(Q(s, a)/T) exactly;
  the policy evaluated is Q's greedy action.
- Continuous actions: an actor π_φ (a tanh-squashed Gaussian, as in SAC) stands for the soft-Q policy, and the
  paper's algorithm alternates a Q step on −J (V^π estimated from `value_samples` actions drawn from π_φ) with an actor
  step on E_{s~ρ_E, a~π_φ}[T log π_φ(a|s) − Q(s, a)]; the policy evaluated is the actor's mean action.

`iq-learn` returns that policy; `iq-learn-transfer` returns the recovered reward r(s, a, s′) = Q(s, a) − γ V^π(s′) (the
one-sample form of the recovery formula), which the harness's RL then trains on like `airl-transfer`'s.

Every setting the paper leaves to its experiments is a named field of `IQLearnConfig`; defaults not checked against
its appendix are ours (the report's deviations).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import gymnasium as gym
import numpy as np
import torch
from torch import nn

from methods import register
from methods.base import Learned, ReportInfo, RunLog, SavedReward, Task
from methods.nets import mlp


@dataclass(frozen=True)
class IQLearnConfig:
    hidden: int = 256
    """Width of the two hidden layers of Q and of the actor (ReLU)."""
    steps: int = 100_000
    """Gradient steps on the offline objective (each: one Q step and, for continuous actions, one actor step)."""
    batch_size: int = 256
    q_lr: float = 3e-4
    actor_lr: float = 3e-5
    gamma: float = 0.99
    temperature: float = 0.01
    """T, the entropy temperature of the soft-Q policy and value."""
    chi2_alpha: float = 0.5
    """α of φ(x) = x − x²/(4α), the χ² regulariser."""
    value_samples: int = 1
    """Actions drawn from the actor to estimate V^π(s) in each Q step (continuous actions)."""
    reward_value_samples: int = 16
    """Actions drawn (a fixed seed) to estimate V^π(s′) in the recovered reward (continuous actions)."""
    log_every: int = 1000


def chi2_phi(x: torch.Tensor, alpha: float) -> torch.Tensor:
    """φ(x) = x − x²/(4α): the χ² divergence's concave function in J."""
    return x - x**2 / (4 * alpha)


def iq_loss(q_sa: torch.Tensor, v_s: torch.Tensor, v_next: torch.Tensor, terminated: torch.Tensor,
            gamma: float, alpha: float) -> torch.Tensor:
    """−J(Q) of offline IQ on a batch of expert transitions: −E[φ(Q(s, a) − γ(1 − d)V(s′))] + E[V(s) − γ(1 − d)V(s′)],
    d = 1 where s′ is terminal (absorbing, value 0)."""
    next_value = gamma * (1.0 - terminated) * v_next
    return -chi2_phi(q_sa - next_value, alpha).mean() + (v_s - next_value).mean()


def soft_value(q: torch.Tensor, temperature: float) -> torch.Tensor:
    """V(s) = T log Σ_a exp(Q(s, a)/T) for discrete actions: the soft-Q policy's exact soft value."""
    return temperature * torch.logsumexp(q / temperature, dim=1)


class TanhGaussianActor(nn.Module):
    """π_φ(a|s): a Gaussian squashed by tanh into the action box, log-probability with the change of variables."""

    LOG_STD_RANGE = (-5.0, 2.0)

    def __init__(self, n_obs: int, n_act: int, hidden: int, low: np.ndarray, high: np.ndarray) -> None:
        super().__init__()
        self.net = mlp(n_obs, hidden, 2, 2 * n_act)
        self.register_buffer("centre", torch.as_tensor((high + low) / 2, dtype=torch.float32))
        self.register_buffer("half_range", torch.as_tensor((high - low) / 2, dtype=torch.float32))

    def _dist(self, obs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        mean, log_std = self.net(obs).chunk(2, dim=-1)
        return mean, log_std.clamp(*self.LOG_STD_RANGE)

    def sample(self, obs: torch.Tensor, generator: torch.Generator | None = None,
               noise: torch.Tensor | None = None) -> tuple[torch.Tensor, torch.Tensor]:
        """A reparameterised action and its log π(a|s); `noise` (|A|,): the standard normal draw to use for every
        row, so that the result for a state does not depend on the batch it is in."""
        mean, log_std = self._dist(obs)
        std = log_std.exp()
        z = noise.expand_as(mean) if noise is not None else torch.randn(mean.shape, generator=generator,
                                                                          device=mean.device)
        u = mean + std * z
        log_u = (-0.5 * ((u - mean) / std) ** 2 - log_std - 0.5 * math.log(2 * math.pi)).sum(-1)
        squashed = torch.tanh(u)
        log_pi = log_u - torch.log(self.half_range * (1 - squashed**2) + 1e-6).sum(-1)
        return self.centre + self.half_range * squashed, log_pi

    def mean_action(self, obs: torch.Tensor) -> torch.Tensor:
        return self.centre + self.half_range * torch.tanh(self._dist(obs)[0])


@dataclass
class SoftQ:
    """What IQ-Learn learns: Q (discrete: s → Q(s, ·); continuous: (s, a) → Q(s, a)) and, for continuous actions, the
    actor standing for its soft policy."""

    q: nn.Module
    actor: TanhGaussianActor | None
    temperature: float

    def q_of(self, obs: torch.Tensor, acts: torch.Tensor) -> torch.Tensor:
        if self.actor is None:
            return self.q(obs).gather(1, acts.long().view(-1, 1)).squeeze(1)
        return self.q(torch.cat([obs, acts], dim=1)).squeeze(1)

    def value(self, obs: torch.Tensor, samples: int, generator: torch.Generator | None = None,
              noise: torch.Tensor | None = None) -> torch.Tensor:
        """V^π(s): exact for discrete actions (`soft_value`), the mean of Q(s, a) − T log π(a|s) over `samples`
        actions a ~ π_φ for continuous ones (`noise` (samples, |A|): the same draws for every state)."""
        if self.actor is None:
            return soft_value(self.q(obs), self.temperature)
        total = torch.zeros(len(obs), device=obs.device)
        for k in range(samples):
            a, log_pi = self.actor.sample(obs, generator, None if noise is None else noise[k])
            total = total + self.q_of(obs, a) - self.temperature * log_pi
        return total / samples


def train_iq(obs: np.ndarray, acts: np.ndarray, next_obs: np.ndarray, terminated: np.ndarray, space: gym.Space,
             cfg: IQLearnConfig, seed: int, device: torch.device, log: RunLog | None = None) -> SoftQ:
    """Offline IQ-Learn on expert transitions (discrete actions as indices from 0)."""
    torch.manual_seed(seed)
    gen = torch.Generator(device=device).manual_seed(seed)
    discrete = isinstance(space, gym.spaces.Discrete)
    o, o2 = (torch.as_tensor(x, dtype=torch.float32, device=device) for x in (obs, next_obs))
    a = torch.as_tensor(acts, dtype=torch.long if discrete else torch.float32, device=device)
    d = torch.as_tensor(terminated, dtype=torch.float32, device=device)
    n_obs = o.shape[1]
    if discrete:
        model = SoftQ(mlp(n_obs, cfg.hidden, 2, int(space.n)).to(device), None, cfg.temperature)
    else:
        n_act = int(np.prod(space.shape))
        actor = TanhGaussianActor(n_obs, n_act, cfg.hidden, space.low, space.high).to(device)
        model = SoftQ(mlp(n_obs + n_act, cfg.hidden, 2, 1).to(device), actor, cfg.temperature)
    q_opt = torch.optim.Adam(model.q.parameters(), lr=cfg.q_lr)
    actor_opt = torch.optim.Adam(model.actor.parameters(), lr=cfg.actor_lr) if model.actor is not None else None
    for step in range(cfg.steps):
        idx = torch.randint(len(o), (min(cfg.batch_size, len(o)),), generator=gen, device=device)
        v_both = model.value(torch.cat([o[idx], o2[idx]]), cfg.value_samples, gen)  # one pass: V(s) and V(s′)
        v_s, v_next = v_both.chunk(2)
        loss = iq_loss(model.q_of(o[idx], a[idx]), v_s, v_next, d[idx], cfg.gamma, cfg.chi2_alpha)
        q_opt.zero_grad(set_to_none=True)
        loss.backward()
        q_opt.step()  # the actor's gradients from V^π are discarded: it moves only in its own step
        if actor_opt is not None:
            sampled, log_pi = model.actor.sample(o[idx], gen)
            actor_loss = (cfg.temperature * log_pi - model.q_of(o[idx], sampled)).mean()
            actor_opt.zero_grad(set_to_none=True)
            actor_loss.backward()
            actor_opt.step()
        if log is not None and (step % cfg.log_every == 0 or step == cfg.steps - 1):
            log.log(step, loss=loss.item(), expert_q=model.q_of(o[idx], a[idx]).mean().item(),
                    expert_value=v_s.mean().item())
    for net in (model.q, model.actor):
        if net is not None:
            net.eval()
    return model


class SoftQPolicy:
    """Discrete: Q's greedy action; continuous: the actor's mean action."""

    def __init__(self, model: SoftQ, space: gym.Space, device: torch.device) -> None:
        self.model, self.space, self.device = model, space, device

    def act(self, obs: np.ndarray) -> np.ndarray:
        o = torch.as_tensor(np.asarray(obs), dtype=torch.float32, device=self.device)
        with torch.no_grad():  # a context, not a decorator: mutmut leaves decorated functions unmutated
            if self.model.actor is None:
                return self.model.q(o).argmax(dim=1).cpu().numpy() + self.space.start
            return self.model.actor.mean_action(o).cpu().numpy()


class RecoveredReward(SavedReward):
    """r(s, a, s′) = Q(s, a) − γ V^π(s′): the reward IQ-Learn's Q implies, on every step (the interface gives no
    terminations, so a terminal s′ is not given value 0 here, as AIRL's shaping term is not)."""

    def __init__(self, model: SoftQ, gamma: float, samples: int, discrete_start: int | None,
                 device: torch.device) -> None:
        # the networks as attributes of their own: what SavedReward saves, restores and halves
        self.q, self.actor, self.temperature = model.q, model.actor, model.temperature
        self.gamma, self.samples, self.discrete_start, self.device = gamma, samples, discrete_start, device

    def reward(self, obs: np.ndarray, acts: np.ndarray, next_obs: np.ndarray) -> np.ndarray:
        with torch.no_grad():  # as in SoftQPolicy.act
            model = SoftQ(self.q, self.actor, self.temperature)
            o, o2 = (torch.as_tensor(np.asarray(x), dtype=torch.float32, device=self.device) for x in (obs, next_obs))
            a = np.asarray(acts)
            if self.discrete_start is not None:
                a = a.reshape(-1) - self.discrete_start
            a = torch.as_tensor(a, dtype=torch.float32, device=self.device)
            noise = None
            if self.actor is not None:  # the same draws for every transition: a function of (s, a, s′) alone
                gen = torch.Generator(device=self.device).manual_seed(0)
                noise = torch.randn((self.samples, a.shape[1]), generator=gen, device=self.device)
            return (model.q_of(o, a) - self.gamma * model.value(o2, self.samples, noise=noise)).cpu().numpy()


def _fit(task: Task, cfg: IQLearnConfig, seed: int, log: RunLog) -> SoftQ:
    space = task.spec.spaces[1]
    acts = task.demos.acts
    if isinstance(space, gym.spaces.Discrete):
        acts = acts - space.start
    return train_iq(task.demos.obs, acts, task.demos.next_obs, task.demos.terminated, space, cfg, seed,
                    task.device, log)


_AMBIGUITIES = ("IQ-Learn (offline): networks 2×`hidden` ReLU, Adam at `q_lr`/`actor_lr`, `steps` × `batch_size`, "
                "entropy `temperature`, χ² `chi2_alpha`, no target network (the objective is differentiated "
                "through V(s′) directly); the telescoped initial-state term averages over the demonstrations' "
                "transitions uniformly, not under the discounted occupancy")


@register
class IQLearn:
    name = "iq-learn"
    needs = frozenset({"expert_actions"})
    returns = "policy"
    config_cls = IQLearnConfig
    description = "IQ-Learn offline (Garg et al. 2021): inverse soft-Q with the χ² regulariser; its soft-Q policy"
    report = ReportInfo("policy", order=45, ambiguities=_AMBIGUITIES)

    def fit(self, task: Task, cfg: IQLearnConfig, seed: int, log: RunLog) -> Learned:
        return Learned(policy=SoftQPolicy(_fit(task, cfg, seed, log), task.spec.spaces[1], task.device))


@register
class IQLearnTransfer:
    name = "iq-learn-transfer"
    needs = frozenset({"expert_actions"})
    returns = "reward"
    config_cls = IQLearnConfig
    description = "IQ-Learn offline, then RL on its recovered reward r = Q(s, a) − γV(s′)"
    report = ReportInfo("reward", order=46, ambiguities=(
        "iq-learn-transfer: iq-learn's Q (its settings above); the reward subtracts γV(s′) on every step, a "
        "terminal s′ included (the reward interface gives no terminations)"))

    def fit(self, task: Task, cfg: IQLearnConfig, seed: int, log: RunLog) -> Learned:
        space = task.spec.spaces[1]
        start = int(space.start) if isinstance(space, gym.spaces.Discrete) else None
        model = _fit(task, cfg, seed, log)
        return Learned(reward=RecoveredReward(model, cfg.gamma, cfg.reward_value_samples, start, task.device))
