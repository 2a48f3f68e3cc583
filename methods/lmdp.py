"""What SOLO-IRL and LogReg-IRL share: the LMDP density-ratio discriminators and the reward they return.

Eq. (12)  D1(s) = σ(f(s)),                f(s) ≈ log u*(s)/p̄(s)                              (Eqs. 13–14)
Eq. (16)  log u*(s, s')/p̄(s, s') = f(s) + r̃(s) + γṼ(s') − Ṽ(s)
Eq. (17)  D2(s, s') = σ(f(s) + r̃(s) + γṼ(s') − Ṽ(s))
"""

from __future__ import annotations

import time
from collections.abc import Callable
from copy import deepcopy
from dataclasses import dataclass
from pathlib import Path
from typing import ClassVar, Literal

import numpy as np
import torch
from torch import nn

from bench.core.config import not_in_run_key, option_added_later
from bench.core.store import atomic_write
from methods.base import SavedReward
from methods.nets import LEAKY_SLOPE, PAPER_DROPOUT, DropoutMasks, Init, initialise, table4_mlp


@dataclass(frozen=True)
class LMDPConfig:
    """What SOLO-IRL and LogReg-IRL share: f, r̃, Ṽ and their two training stages (Table 4)."""

    speed_options: ClassVar[tuple[str, ...]] = ("dropout_masks", "amp", "fused_adam")
    """Fields that change how fast, not what, it computes (within seed-to-seed noise, `bench perf` checks):
    reported as deviations, but a run that sets them is still the faithful method."""
    hidden: int = 1024
    """Width of f, r̃, Ṽ (Table 4: (|S|,1024), (1024,1024), (1024,1024), (1024,1))."""
    disc_dropout: tuple[float, ...] = PAPER_DROPOUT
    """Drop probability after each discriminator layer (Table 4)."""
    lr_f: float = 4e-5
    lr_r: float = 4e-5
    lr_v: float = 4e-5
    epochs_stage1: int = 1000
    steps_per_epoch_stage1: int = 100
    epochs_stage2: int = 1000
    steps_per_epoch_stage2: int = 100
    batch_size: int = 1024
    gamma: float = 0.99
    reward_source: Literal["r", "shaped", "logit"] = "r"
    """What RL trains on: "r" = r̃(s) (the paper's reward), "shaped" = r̃ + γṼ' − Ṽ, "logit" = the D2 logit."""
    dropout_masks: DropoutMasks = option_added_later("torch")
    """"torch" = nn.Dropout; "bits16" = the same dropout with masks drawn ~3x faster (methods.nets.Bits16Dropout)."""
    log_every: int = 10
    """Log curves every this many steps."""
    checkpoint_every: int = not_in_run_key(1000)
    """Save the whole training state every this many steps (resumable reward learning; resumed = uninterrupted)."""
    leaky_slope: float = option_added_later(LEAKY_SLOPE)
    """Negative slope of every leaky ReLU (the paper names none): PyTorch's 0.01, or Chainer's 0.2 (ablation)."""
    init: Init = option_added_later("torch")
    """How f, r̃, Ṽ (and SOLO-IRL's generators) are initialised: PyTorch's default, or Chainer's LeCun-normal
    weights with zero biases (ablation)."""
    amp: Literal["off", "bf16"] = option_added_later("off")
    """bf16 autocast of the forward passes (losses and sigmoid in fp32); `bench perf` compares it with fp32."""
    fused_adam: bool = option_added_later(False)
    """Adam through torch's fused kernel (`fused=True`): the same update rule in one pass over the parameters.
    Adam's step alone is ~4x faster at paper sizes on this CPU (SOLO-IRL's stage-2 networks, 9.1M parameters, one
    thread: 12–26 ms against 61–84 ms), about a tenth of a whole training step; rounding differs, so a run is not
    bit-identical to one without it (`bench perf` checks that the loss curves stay within seed-to-seed noise)."""


def autocast(device: torch.device, amp: str) -> torch.autocast:
    return torch.autocast(device.type, dtype=torch.bfloat16, enabled=amp == "bf16")


def adam(params, cfg: LMDPConfig, **options) -> torch.optim.Adam:
    """Adam (Table 4), through the fused kernel where `cfg.fused_adam` asks for it."""
    return torch.optim.Adam(params, fused=True if cfg.fused_adam else None, **options)


def cast_once(frozen: nn.Module) -> nn.Module:
    """A bf16 copy of a frozen network's linear layers, for use under bf16 autocast.

    Autocast caches its bf16 copy of a weight only while the weight requires grad, so a frozen f would be cast
    again on every call (stage 2 calls it two or three times a step); the copy holds exactly the values autocast
    would make, so the numbers are the same. Other layers (the optional standardisation) stay as they are.
    """
    copy = deepcopy(frozen)
    for m in copy.modules():
        if isinstance(m, nn.Linear):
            m.to(torch.bfloat16)
    return copy


def d2_logit(
    f: nn.Module, r: nn.Module, v: nn.Module, s: torch.Tensor, s_next: torch.Tensor, gamma: float
) -> torch.Tensor:
    """Eq. (16): the logit of D2 (Eq. 17), shape (batch,)."""
    return (f(s) + r(s) + gamma * v(s_next) - v(s)).squeeze(-1)


def scalar_net(n_in: int, hidden: int, dropout: tuple[float, ...], masks: DropoutMasks = "torch",
               slope: float = LEAKY_SLOPE, init: Init = "torch") -> nn.Module:
    """f, r̃ or Ṽ: the Table 4 network with one output."""
    return initialise(table4_mlp(n_in, 1, hidden, dropout, masks, slope), init)


def lmdp_net(n_in: int, cfg: LMDPConfig) -> nn.Module:
    """f, r̃ or Ṽ as `cfg` builds them (width, dropout, masks, leaky slope, init)."""
    return scalar_net(n_in, cfg.hidden, cfg.disc_dropout, cfg.dropout_masks, cfg.leaky_slope, cfg.init)


def eval_forward(state: dict[str, torch.Tensor], slope: float = LEAKY_SLOPE) -> Callable[[torch.Tensor], torch.Tensor]:
    """A `scalar_net`'s forward in eval mode, (batch, |S|) -> (batch,), rebuilt from its state dict alone: its
    Linear layers in order with leaky ReLU between them, after the standardisation that `normalize_obs` puts in
    front (a module with `mean` and `std` buffers, as SOLO-IRL's). Dropout has no parameters and is the identity
    in eval mode, so no config is needed: a checkpoint is enough to score states with a running fit's networks."""
    mean, std = state.get("0.mean"), state.get("0.std")
    prefix = "1." if mean is not None else ""
    index = sorted({int(k[len(prefix):].split(".")[0]) for k in state if k.startswith(prefix) and k.endswith("weight")})
    layers = [(state[f"{prefix}{i}.weight"].float(), state[f"{prefix}{i}.bias"].float()) for i in index]

    def forward(x: torch.Tensor) -> torch.Tensor:
        with torch.no_grad():
            if mean is not None:
                x = (x - mean) / std
            for i, (w, b) in enumerate(layers):
                x = nn.functional.linear(x, w, b)
                if i < len(layers) - 1:
                    x = nn.functional.leaky_relu(x, slope)
            return x.squeeze(-1)

    return forward


class ExpertSampler:
    """Uniform minibatches of (s_t, s_{t+1}) from the expert's transitions, on the training device."""

    def __init__(self, obs: np.ndarray, next_obs: np.ndarray, device: torch.device, seed: int) -> None:
        self.s = torch.as_tensor(obs, dtype=torch.float32, device=device)
        self.s_next = torch.as_tensor(next_obs, dtype=torch.float32, device=device)
        self.gen = torch.Generator(device=device).manual_seed(seed)

    def sample(self, batch: int) -> tuple[torch.Tensor, torch.Tensor]:
        idx = torch.randint(len(self.s), (batch,), generator=self.gen, device=self.s.device)
        return self.s[idx], self.s_next[idx]


class StateReward(SavedReward):
    """The learned reward r̃(s) (with f and Ṽ for diagnostics and shaping), evaluated in batches; saved whole
    (`SavedReward`), so that a finished run's reward can be diagnosed again without retraining it.

    `reward` is what RL trains on by default: r̃(s_t) alone. `shaped` is r̃(s) + γṼ(s') − Ṽ(s).
    """

    def __init__(self, f: nn.Module, r: nn.Module, v: nn.Module, gamma: float, device: torch.device) -> None:
        self.f, self.r, self.v = f.eval(), r.eval(), v.eval()
        self.gamma, self.device = gamma, device

    def _net(self, net: nn.Module, obs: np.ndarray) -> np.ndarray:
        with torch.no_grad():
            x = torch.as_tensor(np.ascontiguousarray(obs), dtype=torch.float32, device=self.device)  # any view
            return net(x).squeeze(-1).double().cpu().numpy()

    def reward(self, obs: np.ndarray, acts: np.ndarray | None, next_obs: np.ndarray) -> np.ndarray:
        return self._net(self.r, obs)

    def shaped(self, obs: np.ndarray, acts: np.ndarray | None, next_obs: np.ndarray) -> np.ndarray:
        return self._net(self.r, obs) + self.gamma * self._net(self.v, next_obs) - self._net(self.v, obs)

    def state_score(self, obs: np.ndarray) -> np.ndarray:
        """f(s): the stage-1 log density ratio, "expertness" of a state."""
        return self._net(self.f, obs)

    def value(self, obs: np.ndarray) -> np.ndarray:
        return self._net(self.v, obs)


class Checkpoint:
    """Resumable reward learning: every module, optimiser, RNG and curve so far, in one file, every `every`
    steps. Restored exactly, a killed fit continues to the same networks an uninterrupted one reaches; its wall
    time counts every attempt."""

    def __init__(self, path: Path | None, every: int, generators: dict[str, torch.Generator],
                 leaky_slope: float = LEAKY_SLOPE) -> None:
        self.path, self.every, self.generators, self.leaky_slope = path, every, generators, leaky_slope
        self.state = torch.load(path, weights_only=True) if path is not None and path.exists() else None

    def resume(self, stage: str, modules: dict, log) -> int:
        """The step `stage` starts at: 0, where the checkpoint stopped, or the end if it was past `stage`."""
        if self.state is None:
            return 0
        order = list(self.state["totals"])  # the stages, in the order they run
        if order.index(self.state["stage"]) < order.index(stage):
            return 0
        # The cost of reward learning is summed over every attempt (checkpoints before this field lack it).
        log.started = time.monotonic() - self.state.get("wall_s", 0.0)
        for name, module in modules.items():
            if name in self.state["modules"]:  # a finished stage's optimisers are not kept
                module.load_state_dict(self.state["modules"][name])
        if order.index(self.state["stage"]) > order.index(stage):
            return self.state["totals"][stage]
        for name, gen in self.generators.items():
            gen.set_state(self.state["rng"][name])
        torch.set_rng_state(self.state["rng"]["torch"])  # dropout masks
        log.curves.clear()
        log.curves.update({k: [tuple(p) for p in v] for k, v in self.state["curves"].items()})
        return self.state["step"]

    @staticmethod
    def progress(path: Path) -> tuple[str, int, int, float | None]:
        """(stage, steps done over both stages, steps in all, wall s or None where not recorded) of a file."""
        state = torch.load(path, weights_only=True, map_location="cpu")
        totals = state["totals"]  # every stage's steps, in the order they run
        before = list(totals)[: list(totals).index(state["stage"])]
        done = state["step"] + sum(totals[s] for s in before)
        return state["stage"], done, sum(totals.values()), state.get("wall_s")

    @staticmethod
    def networks(path: Path) -> dict[str, Callable[[torch.Tensor], torch.Tensor]]:
        """f, and from stage 2 on r̃ and Ṽ ("f", "r", "v"), of a file, as their eval-mode forwards (`eval_forward`):
        what a fit still running has learned so far (`bench status --diagnose`)."""
        state = torch.load(path, weights_only=True, map_location="cpu")
        modules, slope = state["modules"], state.get("leaky_slope", LEAKY_SLOPE)
        return {name: eval_forward(modules[name], slope) for name in ("f", "r", "v") if name in modules}

    def step(self, stage: str, done: int, totals: dict[str, int], modules: dict, log) -> None:
        if self.path is None or (done % self.every and done != totals[stage]):
            return
        state = {
            "stage": stage, "step": done, "totals": totals,
            "modules": {k: m.state_dict() for k, m in modules.items()},
            "rng": {**{k: g.get_state() for k, g in self.generators.items()}, "torch": torch.get_rng_state()},
            "curves": {k: [list(p) for p in v] for k, v in log.curves.items()},
            "wall_s": time.monotonic() - log.started,
            "leaky_slope": self.leaky_slope,  # what `networks` needs to rebuild the forwards
        }
        self.path.parent.mkdir(parents=True, exist_ok=True)
        atomic_write(self.path, lambda tmp: torch.save(state, tmp))
