"""Small tasks with known answers for the reward-learning methods."""

from __future__ import annotations

import dataclasses

import numpy as np
from scipy.special import logsumexp

from bench.core.demos import Demonstrations
from bench.core.envs import NoiseSpec, NormalNoise, get_spec


def _demos(obs: np.ndarray, next_obs: np.ndarray, lengths: np.ndarray) -> Demonstrations:
    n = len(obs)
    return Demonstrations(
        obs.astype(np.float32), next_obs.astype(np.float32), np.zeros(n, dtype=np.int64), np.zeros(n),
        np.zeros(n, dtype=bool), np.zeros(n, dtype=bool), lengths.astype(np.int64),
    )


@dataclasses.dataclass
class ChainLMDP:
    """A K-state chain: p̄ moves left, stays or moves right uniformly (clamped at the ends); reward r(s) known.

    V solves the linear Bellman equation (Eq. 6) in log form, V = r + log Σ p̄ exp(γV'), and the expert
    follows the optimal control u* (Eq. 7). States are one-hot vectors.
    """

    k: int = 8
    gamma: float = 0.99

    def __post_init__(self) -> None:
        self.r = np.sin(np.arange(self.k) * 1.3) - 0.5 * (np.arange(self.k) / self.k)
        p = np.zeros((self.k, self.k))
        for s in range(self.k):
            for d in (-1, 0, 1):
                p[s, min(max(s + d, 0), self.k - 1)] += 1 / 3
        self.p_bar = p
        v = np.zeros(self.k)
        for _ in range(20_000):
            v_new = self.r + logsumexp(self.gamma * v[None, :], b=p, axis=1)
            if np.max(np.abs(v_new - v)) < 1e-10:
                break
            v = v_new
        self.v = v
        logits = np.log(np.where(p > 0, p, 1e-300)) + self.gamma * v[None, :]
        self.u_star = np.exp(logits - logsumexp(logits, axis=1, keepdims=True)) * (p > 0)

    def sample(self, control: np.ndarray, n_episodes: int, length: int, seed: int) -> Demonstrations:
        rng = np.random.default_rng(seed)
        eye = np.eye(self.k)
        obs, nxt = [], []
        for _ in range(n_episodes):
            s = rng.integers(self.k)
            for _ in range(length):
                s2 = rng.choice(self.k, p=control[s])
                obs.append(eye[s])
                nxt.append(eye[s2])
                s = s2
        return _demos(np.array(obs), np.array(nxt), np.full(n_episodes, length))


def ring(n_episodes: int, length: int, seed: int, radius_noise: float = 0.03) -> Demonstrations:
    """A 2-D expert that circles the unit ring (θ advances 0.1 a step), with a little noise."""
    rng = np.random.default_rng(seed)
    states = []
    for _ in range(n_episodes):
        theta = rng.uniform(0, 2 * np.pi) + 0.1 * np.arange(length + 1)
        r = 1 + radius_noise * rng.standard_normal(length + 1)
        states.append(np.stack([r * np.cos(theta), r * np.sin(theta)], axis=1))
    obs = np.concatenate([s[:-1] for s in states])
    nxt = np.concatenate([s[1:] for s in states])
    return _demos(obs, nxt, np.full(n_episodes, length))


def far_from_ring(n: int, seed: int) -> np.ndarray:
    """Points in [-3, 3]² at least 0.5 from the unit ring."""
    rng = np.random.default_rng(seed)
    pts = rng.uniform(-3, 3, size=(8 * n, 2))
    keep = np.abs(np.linalg.norm(pts, axis=1) - 1) > 0.5
    return pts[keep][:n].astype(np.float32)


def toy_spec(std: float):
    """A spec for the 2-D toy: only SOLO-IRL's noise is read from it."""
    return dataclasses.replace(get_spec("Pendulum-v1"), noise=NoiseSpec((NormalNoise(std**2),), source="toy"))
