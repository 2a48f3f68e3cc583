"""One integer per run derives every RNG. Evaluation and demonstration episodes get seeds of their own range,
so that they never reuse a training seed."""

from __future__ import annotations

import random

import numpy as np
import torch

EVAL_SEED_BASE = 1_000_000
DEMO_SEED_BASE = 2_000_000
BASELINE_SEED_BASE = 3_000_000
HELD_OUT_SEED_BASE = 4_000_000
SELECTION_SEED_BASE = 5_000_000
"""Episodes that choose between expert candidates: no demonstration, diagnostic or grid evaluation uses them."""
LADDER_SEED_BASE = 6_000_000
"""The policy ladder's episodes (`bench.stages.diagnostics.LADDER`): seeds no other data uses."""
EPISODES_PER_SEED = 100_000


def episode_seeds(base: int, seed: int, n_episodes: int) -> list[int]:
    """Seeds for `n_episodes` env resets: disjoint across bases and run seeds."""
    start = base + seed * EPISODES_PER_SEED
    return list(range(start, start + n_episodes))


def seed_everything(seed: int) -> torch.Generator:
    """Seed the global RNGs libraries use behind our back (SB3, torch init), return a torch generator."""
    random.seed(seed)
    np.random.seed(seed % 2**32)
    torch.manual_seed(seed)
    return torch.Generator().manual_seed(seed)
