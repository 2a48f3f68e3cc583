"""`bench perf`: SOLO-IRL's (or LogReg-IRL's) training throughput at paper network sizes against this machine's
own matmul peak, both measured in the same run (the machine is noisy; only ratios within one run mean anything).

- peak: best-of-rounds FLOP/s of a square matmul, fp32 and bf16;
- the method: FLOPs per training step counted by torch's FlopCounterMode on the real `fit`, divided by the wall
  time per step of the real `fit` (|S| = 24 as BipedalWalker, Table 4 widths, batch 1024);
- variants: fp32; bf16 autocast; bf16 autocast with `dropout_masks="bits16"` (the same dropout, masks drawn
  faster: methods.nets.Bits16Dropout); and that with `fused_adam` (Adam's fused kernel);
- agreement: the loss curves of each variant differ from fp32 by no more than two fp32 runs with different seeds
  do ("within noise").
"""

from __future__ import annotations

import time
from dataclasses import dataclass, replace

import numpy as np
import torch
from torch.utils.flop_counter import FlopCounterMode

from bench.core.demos import Demonstrations
from bench.core.envs import get_spec
from methods import get_method
from methods.base import RunLog, Task
from methods.nets import pick_device


def matmul_peak(dtype: torch.dtype, device: torch.device, n: int = 2048, reps: int = 8, rounds: int = 3) -> float:
    a = torch.randn(n, n, dtype=dtype, device=device)
    b = torch.randn(n, n, dtype=dtype, device=device)
    best = 0.0
    for _ in range(rounds + 1):  # the first round warms up
        _sync(device)
        t0 = time.perf_counter()
        for _ in range(reps):
            a @ b
        _sync(device)
        best = max(best, 2 * n**3 * reps / (time.perf_counter() - t0))
    return best


def _sync(device: torch.device) -> None:
    if device.type == "cuda":
        torch.cuda.synchronize()


METHODS = ("solo-irl", "logreg-irl")


def _synthetic_task(obs_dim: int, n: int, device: torch.device) -> Task:
    """Expert states ~ N(0, 1), baseline states (LogReg-IRL) ~ N(1, 1): only the sizes matter here."""
    rng = np.random.default_rng(0)

    def demos(shift: float) -> Demonstrations:
        obs = (rng.standard_normal((n + 1, obs_dim)) + shift).astype(np.float32)
        return Demonstrations(obs[:-1], obs[1:], np.zeros(n, dtype=np.int64), np.zeros(n), np.zeros(n, bool),
                              np.zeros(n, bool), np.array([n]))

    return Task(get_spec("BipedalWalker-v3"), demos(0.0), demos(1.0), device, None)


def _fit(task: Task, method: str, cfg, seed: int = 0) -> RunLog:
    log = RunLog()
    get_method(method).fit(task, cfg, seed, log)
    return log


@dataclass(frozen=True)
class Throughput:
    flops_per_step: float
    seconds_per_step: float

    @property
    def flops(self) -> float:
        return self.flops_per_step / self.seconds_per_step


def throughput(task: Task, method: str, cfg, steps: int) -> Throughput:
    """Per training step (stage 1 and 2 alike), averaged over `steps` steps of each stage."""
    one = replace(cfg, epochs_stage1=1, epochs_stage2=1, steps_per_epoch_stage1=1, steps_per_epoch_stage2=1)
    counter = FlopCounterMode(display=False)
    with counter:
        _fit(task, method, one)
    flops = counter.get_total_flops() / 2
    _fit(task, method, one)  # warm-up
    many = replace(one, steps_per_epoch_stage1=steps, steps_per_epoch_stage2=steps)
    _sync(task.device)
    t0 = time.perf_counter()
    _fit(task, method, many)
    _sync(task.device)
    t_many = time.perf_counter() - t0
    t0 = time.perf_counter()
    _fit(task, method, one)
    _sync(task.device)
    t_one = time.perf_counter() - t0
    # Subtract set-up (network construction), which a 1-step fit costs as well.
    return Throughput(flops, max(t_many - t_one, 1e-9) / (2 * (steps - 1)))


VARIANTS = {  # name: (amp, dropout masks, fused Adam)
    "fp32": ("off", "torch", False),
    "bf16": ("bf16", "torch", False),
    "bf16+bits16": ("bf16", "bits16", False),
    "bf16+bits16+fused": ("bf16", "bits16", True),
}


def variant(cfg, name: str):
    """`cfg` with one of VARIANTS' speed options."""
    amp, masks, fused = VARIANTS[name]
    return replace(cfg, amp=amp, dropout_masks=masks, fused_adam=fused)


def loss_agreement(task: Task, method: str, cfg, steps: int) -> dict[str, float]:
    """Mean |Δ| of the logged losses against fp32 seed 0, per variant but fp32 (same seed; bits16 masks are another
    mask stream), and of fp32 seed 1 ("fp32 seed 1": the noise a variant must stay within)."""
    short = replace(cfg, epochs_stage1=1, epochs_stage2=1, steps_per_epoch_stage1=steps,
                    steps_per_epoch_stage2=steps, log_every=1)

    def curves(c, seed):
        log = _fit(task, method, c, seed)
        keys = sorted(k for k in log.curves if "_loss_" in k)  # D's and, for SOLO-IRL, G's losses per stage
        return np.concatenate([[v for _, v in log.curves[k]] for k in keys])

    fp32 = variant(short, "fp32")
    reference = curves(fp32, 0)

    def gap(c, seed=0):
        return float(np.mean(np.abs(curves(c, seed) - reference)))

    return {**{name: gap(variant(short, name)) for name in VARIANTS if name != "fp32"}, "fp32 seed 1": gap(fp32, 1)}


def _config(method: str, hidden: int, batch: int):
    """Table 4 at the given width and batch (the generators of SOLO-IRL as wide as the discriminators)."""
    widths = {"hidden": hidden, "gen_hidden": hidden} if method == "solo-irl" else {"hidden": hidden}
    return get_method(method).config_cls(batch_size=batch, **widths)


def run(method: str = "solo-irl", obs_dim: int = 24, hidden: int = 1024, batch: int = 1024, steps: int = 10,
        agreement_steps: int = 200, device: torch.device | None = None, peak_size: int = 2048) -> dict:
    device = device or pick_device()
    task = _synthetic_task(obs_dim, 20_000, device)
    base = _config(method, hidden, batch)
    out: dict = {"method": method, "device": str(device), "threads": torch.get_num_threads(), "obs_dim": obs_dim,
                 "hidden": hidden, "batch": batch}
    for name, dtype in (("fp32", torch.float32), ("bf16", torch.bfloat16)):
        out[f"peak_{name}"] = matmul_peak(dtype, device, n=peak_size)
    for name, (amp, _, _) in VARIANTS.items():
        tp = throughput(task, method, variant(base, name), steps)
        out[f"step_{name}"] = {"flops_per_step": tp.flops_per_step, "seconds_per_step": tp.seconds_per_step,
                               "flops": tp.flops, "peak": "fp32" if amp == "off" else "bf16"}
    small = _config(method, min(hidden, 256), min(batch, 256))
    out["agreement"] = loss_agreement(task, method, small, agreement_steps)
    return out
