"""Evaluation: N episodes with fixed seeds, deterministic actions, the env's true return as the score.

Given the learned reward the policy was trained on, the same episodes are also scored by it (discounted with RL's
γ): set beside the expert's episodes' learned return, this tells a reward whose optimum is not the expert's
behaviour (the policy out-earns the expert under it) from RL that did not optimise the reward (it earns less)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from bench.core.envs import EnvSpec
from bench.core.policies import Policy
from bench.core.rollout import rollout
from bench.core.seeding import EVAL_SEED_BASE, episode_seeds
from bench.stages.diagnostics import discounted_return


@dataclass(frozen=True)
class EvalResult:
    """Per-episode true returns, lengths and whether the env terminated the episode (rather than truncating it),
    and the discounted learned-reward returns where a learned reward was given; aggregation belongs to the
    report's statistics."""

    returns: np.ndarray
    lengths: np.ndarray
    seeds: tuple[int, ...]
    terminated: np.ndarray
    learned_returns: np.ndarray | None = None
    survival_paid: np.ndarray | None = None
    """Per episode: the healthy bonus the true return holds (`EnvSpec.survival_info`), where the env pays one."""
    absorbing_steps: np.ndarray | None = None
    """Per episode: the steps it spent in an absorbing state (under `fixed`, BipedalWalker after its fall)."""
    visited: np.ndarray | None = None
    """Every state the policy's episodes visited, where a learned reward was given (its map's range; not recorded)."""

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
            "terminated": self.terminated.tolist(),
            **({"learned_returns": self.learned_returns.tolist()} if self.learned_returns is not None else {}),
            **({"survival_paid": self.survival_paid.tolist()} if self.survival_paid is not None else {}),
            **({"absorbing_steps": self.absorbing_steps.tolist()} if self.absorbing_steps is not None else {}),
            "first_seed": self.seeds[0],
        }


def evaluate(
    policy: Policy, spec: EnvSpec, n_episodes: int, seed: int, reward=None, gamma: float = 0.99,
    seed_base: int = EVAL_SEED_BASE,
) -> EvalResult:
    """Run `n_episodes` seeded episodes of `policy`; seeds never overlap training or demonstration seeds.
    With `reward` (a model with `reward(obs, acts, next_obs)`), also each episode's Σ γ^t r̃_t under it.
    `seed_base` picks another range of episode seeds (`SELECTION_SEED_BASE`: choosing an expert)."""
    seeds = episode_seeds(seed_base, seed, n_episodes)
    episodes = rollout(policy, spec, seeds, record=reward is not None)
    learned = None
    if reward is not None:
        learned = np.array([discounted_return(reward.reward(np.array(e.obs), np.array(e.acts), np.array(e.next_obs)),
                                              gamma) for e in episodes])
    return EvalResult(
        returns=np.array([e.ret for e in episodes]),
        lengths=np.array([len(e) for e in episodes]),
        seeds=tuple(seeds),
        terminated=np.array([e.terminated for e in episodes]),
        learned_returns=learned,
        survival_paid=np.array([e.survival for e in episodes]) if spec.survival_info is not None else None,
        absorbing_steps=np.array([e.absorbing for e in episodes]),
        visited=np.concatenate([np.array(e.obs) for e in episodes]) if reward is not None else None,
    )
