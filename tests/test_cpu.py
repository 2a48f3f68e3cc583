"""glibc keeps freed activation-sized blocks for reuse once `keep_freed_memory` has run: a paper-size training
step stops page-faulting its activations in anew."""

from __future__ import annotations

import platform
import subprocess
import sys

import pytest

_FAULTS_PER_STEP = """
import resource, sys, torch
torch.set_num_threads(1)
if sys.argv[1] == "keep":
    from bench.cpu import keep_freed_memory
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


def _faults_per_step(mode: str) -> float:
    out = subprocess.run([sys.executable, "-c", _FAULTS_PER_STEP, mode], capture_output=True, text=True, check=True)
    return float(out.stdout.strip())


@pytest.mark.skipif(platform.system() != "Linux" or platform.libc_ver()[0] != "glibc", reason="glibc only")
def test_paper_size_steps_reuse_freed_activations():
    default, kept = _faults_per_step("default"), _faults_per_step("keep")
    assert kept < default / 10, (default, kept)
