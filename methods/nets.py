"""The paper's network (Table 4), shared by the methods that use it.

Layers (in, h), (h, h), (h, h), (h, out) with h = 1024 at the paper budget; leaky ReLU after the first three;
dropout probability p_i applied to the output of layer i (Chainer's `F.dropout(h, ratio)`: p is the drop
probability), so the paper's (0.0, 0.7, 0.7, 0.0) drops after hidden layers 2 and 3.
"""

from __future__ import annotations

from collections.abc import Sequence

import torch
from torch import nn

PAPER_DROPOUT = (0.0, 0.7, 0.7, 0.0)


def table4_mlp(n_in: int, n_out: int, hidden: int, dropout: Sequence[float] = (0.0, 0.0, 0.0, 0.0)) -> nn.Sequential:
    if len(dropout) != 4:
        raise ValueError(f"Table 4 networks have 4 layers, got {len(dropout)} dropout probabilities")
    sizes = [n_in, hidden, hidden, hidden, n_out]
    layers: list[nn.Module] = []
    for i in range(4):
        layers.append(nn.Linear(sizes[i], sizes[i + 1]))
        if i < 3:
            layers.append(nn.LeakyReLU())
        if dropout[i] > 0:
            layers.append(nn.Dropout(dropout[i]))
    return nn.Sequential(*layers)


def pick_device() -> torch.device:
    """CUDA when present, CPU otherwise."""
    return torch.device("cuda" if torch.cuda.is_available() else "cpu")
