"""glibc keeps freed activation-sized blocks for reuse once `keep_freed_memory` has run: a paper-size training
step stops page-faulting its activations in anew. `configure` flushes denormals to zero."""

from __future__ import annotations

import platform
import subprocess
import sys

import pytest

_FAULTS_PER_STEP = """
import resource, sys, torch
torch.set_num_threads(1)
if sys.argv[1] == "keep":
    from bench.core.cpu import keep_freed_memory
    assert keep_freed_memory()
from methods.nets import PAPER_DROPOUT, descend, table4_mlp
f = table4_mlp(4, 1, 1024, PAPER_DROPOUT)
opt = torch.optim.Adam(f.parameters())
s = torch.randn(2048, 4)
def step():
    with torch.autocast("cpu", dtype=torch.bfloat16):
        out = f(s)
    descend(opt, out.float().square().mean())
for _ in range(3):  # warm-up: Adam's moments, the heap's steady size
    step()
faults = []
for _ in range(5):
    before = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
    step()
    faults.append(resource.getrusage(resource.RUSAGE_SELF).ru_minflt - before)
print(sorted(faults)[2])  # the median step: a one-off heap growth in one step does not count
"""


def _run(script: str, mode: str) -> list[float]:
    """The numbers `script` prints, run in a fresh interpreter (process settings must not leak between modes)."""
    out = subprocess.run([sys.executable, "-c", script, mode], capture_output=True, text=True, check=True)
    return [float(x) for x in out.stdout.split()]


def _faults_per_step(mode: str) -> float:
    return _run(_FAULTS_PER_STEP, mode)[0]


def _bf16_is_emulated() -> bool:
    import torch

    return torch.backends.cpu.get_cpu_capability() in ("DEFAULT", "AVX2")


@pytest.mark.skipif(platform.system() != "Linux" or platform.libc_ver()[0] != "glibc", reason="glibc only")
@pytest.mark.skipif(_bf16_is_emulated(), reason="bf16 is emulated on this CPU: a step takes seconds, its allocations "
                    "differ, and the default's faults vary from 0 to thousands between runs (seen on AVX2)")
@pytest.mark.slow  # two subprocesses at the paper's network size
def test_paper_size_steps_reuse_freed_activations():
    default, kept = _faults_per_step("default"), _faults_per_step("keep")
    assert kept < default / 10, (default, kept)


_DENORMAL_AFTER_CONFIGURE = """
import sys, torch
if sys.argv[1] == "configure":
    from bench.core.cpu import configure
    configure(1)
tiny = torch.finfo(torch.float32).tiny
w = torch.full((64, 64), tiny / 4)  # denormal weights, as weight decay leaves them
print((w @ torch.ones(64, 1)).abs().max().item(), (torch.tensor([tiny]) / 8).item())
"""


@pytest.mark.skipif(platform.machine().lower() not in ("x86_64", "amd64"), reason="flush-to-zero is x86's")
def test_configure_flushes_denormals_to_zero():
    assert all(x > 0 for x in _run(_DENORMAL_AFTER_CONFIGURE, "default"))  # IEEE gradual underflow without it
    assert _run(_DENORMAL_AFTER_CONFIGURE, "configure") == [0.0, 0.0]
