"""The paper's network (Table 4), shared by the methods that use it.

Layers (in, h), (h, h), (h, h), (h, out) with h = 1024 at the paper budget; leaky ReLU after the first three;
dropout probability p_i applied to the output of layer i (Chainer's `F.dropout(h, ratio)`: p is the drop
probability), so the paper's (0.0, 0.7, 0.7, 0.0) drops after hidden layers 2 and 3.
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from typing import Literal

import numpy as np
import torch
from torch import nn

PAPER_DROPOUT = (0.0, 0.7, 0.7, 0.0)

DropoutMasks = Literal["torch", "bits16"]
"""How dropout draws its masks: "torch" = nn.Dropout (Bernoulli draws); "bits16" = `Bits16Dropout`."""


class Bits16Dropout(nn.Module):
    """Dropout whose mask comes from 16-bit uniform integers, four per 64-bit random draw.

    Why: torch's CPU dropout draws one Bernoulli variable at a time, ~11 ms for a 1024x1024 activation, five
    times a bf16 matmul of that size; this draws the same mask in ~2.5 ms (`bench perf` measures the effect on a
    SOLO-IRL step). A unit is dropped when its integer u in [0, 2^16) is below round(p * 2^16), so the drop
    probability is p to within 2^-17 (0.7 -> 0.699997); kept units are scaled by 1 / (1 - p) as nn.Dropout does.
    The masks come from torch's global generator like nn.Dropout's, but as another stream: same distribution,
    different numbers.
    """

    def __init__(self, p: float) -> None:
        super().__init__()
        if not 0.0 <= p < 1.0:
            raise ValueError(f"dropout probability must be in [0, 1), got {p}")
        self.p = p
        self.threshold = round(p * 2**16) - 2**15  # compared with the bits read as signed int16

    def forward(self, h: torch.Tensor) -> torch.Tensor:
        if not self.training or self.p == 0.0:
            return h
        n = h.numel()
        # All 64 bits uniform (a bare random_() leaves the sign bit 0, which would bias every fourth lane).
        bits = torch.empty((n + 3) // 4, dtype=torch.int64, device=h.device).random_(-(2**63), 2**63 - 1)
        keep = bits.view(torch.int16)[:n].view(h.shape) >= self.threshold
        # Read as uint8 (same bytes, 0 or 1): torch converts uint8 to float ~6x faster than bool on this CPU.
        mask = keep.view(torch.uint8).to(h.dtype)
        return h * (mask * (1.0 / (1.0 - self.p)))

    def extra_repr(self) -> str:
        return f"p={self.p}"


LEAKY_SLOPE = 0.01
"""PyTorch's default negative slope of leaky ReLU; the paper names none (Chainer, its RL library's base, uses 0.2)."""

Init = Literal["torch", "lecun_normal"]
"""How Linear layers start: "torch" = PyTorch's default (Kaiming-uniform weights, uniform biases); "lecun_normal" =
N(0, 1/fan_in) weights and zero biases, Chainer's default for `L.Linear` (the paper's implementation stack)."""


def initialise(net: nn.Module, init: Init) -> nn.Module:
    """Re-initialise every Linear layer of `net` (in place) unless `init` is PyTorch's default, which the layers
    already have: the default path draws no random numbers, so runs made before this option are unchanged."""
    if init == "lecun_normal":
        for m in net.modules():
            if isinstance(m, nn.Linear):
                nn.init.normal_(m.weight, std=m.in_features**-0.5)
                nn.init.zeros_(m.bias)
    return net


def table4_mlp(
    n_in: int, n_out: int, hidden: int, dropout: Sequence[float] = (0.0, 0.0, 0.0, 0.0),
    masks: DropoutMasks = "torch", slope: float = LEAKY_SLOPE,
) -> nn.Sequential:
    if len(dropout) != 4:
        raise ValueError(f"Table 4 networks have 4 layers, got {len(dropout)} dropout probabilities")
    sizes = [n_in, hidden, hidden, hidden, n_out]
    layers: list[nn.Module] = []
    for i in range(4):
        layers.append(nn.Linear(sizes[i], sizes[i + 1]))
        if i < 3:
            layers.append(nn.LeakyReLU(slope))
        if dropout[i] > 0:
            layers.append(nn.Dropout(dropout[i]) if masks == "torch" else Bits16Dropout(dropout[i]))
    return nn.Sequential(*layers)


class Standardise(nn.Module):
    """(x − mean) / std per dimension, the statistics kept as buffers (saved and loaded with the network)."""

    def __init__(self, mean: np.ndarray, std: np.ndarray) -> None:
        super().__init__()
        self.register_buffer("mean", torch.as_tensor(mean, dtype=torch.float32))
        self.register_buffer("std", torch.as_tensor(std, dtype=torch.float32))

    @classmethod
    def of(cls, states: np.ndarray) -> Standardise:
        """Standardise by `states`' mean and std. A dimension that never varies in them (BipedalWalker's last lidar
        ray on flat ground) is only centred: divided by ~0, any deviation from it would become ~1e4."""
        std = states.std(0)
        return cls(states.mean(0), np.where(std > 1e-6, std + 1e-6, 1.0))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return (x - self.mean) / self.std


def mlp(n_in: int, hidden: int, n_hidden: int, n_out: int, activation: type[nn.Module] = nn.ReLU) -> nn.Sequential:
    """`n_hidden` layers of width `hidden`, each followed by `activation`, then a linear output layer."""
    layers: list[nn.Module] = []
    for i in range(n_hidden):
        layers += [nn.Linear(n_in if i == 0 else hidden, hidden), activation()]
    return nn.Sequential(*layers, nn.Linear(hidden, n_out))


def descend(opt: torch.optim.Optimizer, loss: torch.Tensor) -> None:
    """One gradient step of `opt` on `loss`."""
    opt.zero_grad(set_to_none=True)
    loss.backward()
    opt.step()


@contextmanager
def without_weight_grads(*nets: nn.Module) -> Iterator[None]:
    """Forward passes through `nets` whose backward needs no gradient of their weights: a generator's step
    through its discriminator. Autograd would otherwise compute those gradients (about half of the backward
    pass through the discriminators) only for the next `zero_grad` to discard them. Input gradients, and so every
    number the step produces, are unchanged; weights that were already frozen stay frozen."""
    params = [p for net in nets for p in net.parameters() if p.requires_grad]
    for p in params:
        p.requires_grad_(False)
    try:
        yield
    finally:
        for p in params:
            p.requires_grad_(True)


def pick_device() -> torch.device:
    """CUDA when present, CPU otherwise."""
    return torch.device("cuda" if torch.cuda.is_available() else "cpu")
