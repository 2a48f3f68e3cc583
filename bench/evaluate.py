"""Evaluation: N episodes with fixed seeds, deterministic actions, the env's true return as the score."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from bench.envs import EnvSpec
from bench.policies import Policy
from bench.rollout import rollout
from bench.seeding import EVAL_SEED_BASE, episode_seeds


@dataclass(frozen=True)
class EvalResult:
    """Per-episode true returns and lengths; aggregation belongs to the report's statistics."""

    returns: np.ndarray
    lengths: np.ndarray
    seeds: tuple[int, ...]

    @property
    def mean(self) -> float:
        return float(np.mean(self.returns))

    @property
    def std(self) -> float:
        return float(np.std(self.returns))

    def to_dict(self) -> dict:
        return {
            "mean": self.mean,
            "std": self.std,
            "n_episodes": len(self.returns),
            "returns": self.returns.tolist(),
            "lengths": self.lengths.tolist(),
            "first_seed": self.seeds[0],
        }


def evaluate(policy: Policy, spec: EnvSpec, n_episodes: int, seed: int) -> EvalResult:
    """Run `n_episodes` seeded episodes of `policy`; seeds never overlap training or demonstration seeds."""
    seeds = episode_seeds(EVAL_SEED_BASE, seed, n_episodes)
    episodes = rollout(policy, spec, seeds)
    return EvalResult(
        returns=np.array([e.ret for e in episodes]),
        lengths=np.array([len(e) for e in episodes]),
        seeds=tuple(seeds),
    )
