"""Process settings for training on CPUs: torch's thread count, glibc's handling of large allocations, and
denormal floats.

glibc serves every allocation above its mmap threshold (128 KiB to 32 MiB, adapting) with a fresh mmap and
returns it with munmap on free (and trims the heap's top), so the activations of a width-1024 network (a
2048 x 1024 bf16 tensor is 4 MiB) are page-faulted in again, one 4 KiB page at a time: ~10,000 faults per
LogReg-IRL paper-size step, elementwise ops (leaky ReLU, dropout, casts) paying more for faults than for
arithmetic. Raising the mmap threshold to its maximum and never trimming keeps freed blocks for reuse: ~100
faults per step, and one-thread steps 10-25% faster in A/B runs (tests/test_cpu.py checks the faults).
Memory is only reused differently; the numbers are bit-identical (checked on SOLO-IRL and LogReg-IRL fits).

Denormals (|x| < 1.2e-38 in fp32) are flushed to zero. Weights that weight decay drives toward zero end there:
after LogReg-IRL's paper-budget CartPole run (weight decay 1e-3, 200,000 steps) 25% of f's, 59% of Ṽ's and 68%
of r̃'s parameters were denormal, and x86 arithmetic on denormals is slow: a one-thread bf16-autocast Adam step
of those networks (batch 1024) took 2.0-2.5x as long as one of a fresh network, and with flushing the same as a
fresh one. Flushing changes only values below 1.2e-38, far below fp32 resolution of any output they feed.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import logging

log = logging.getLogger(__name__)

_M_TRIM_THRESHOLD = -1  # mallopt parameters, from glibc's <malloc.h>
_M_MMAP_THRESHOLD = -3
_MMAP_THRESHOLD_MAX = 32 * 1024 * 1024  # glibc's upper limit on 64-bit (larger values are refused)
_NEVER_TRIM = 2**31 - 1


def keep_freed_memory() -> bool:
    """Tell glibc's malloc to reuse freed blocks of up to 32 MiB instead of unmapping them; False where the C
    library is not glibc (the setting is then the platform's own)."""
    name = ctypes.util.find_library("c")
    try:
        libc = ctypes.CDLL(name)
        mallopt = libc.mallopt
    except (OSError, AttributeError, TypeError):
        return False
    mallopt.argtypes, mallopt.restype = [ctypes.c_int, ctypes.c_int], ctypes.c_int
    ok = mallopt(_M_MMAP_THRESHOLD, _MMAP_THRESHOLD_MAX) == 1 and mallopt(_M_TRIM_THRESHOLD, _NEVER_TRIM) == 1
    if not ok:
        log.debug("mallopt refused the settings; allocations stay as the C library does them")
    return ok


def configure(threads: int) -> None:
    """Torch threads (0: torch's default, all cores), denormals flushed to zero, and `keep_freed_memory`, for this
    process."""
    import torch

    # Before the thread pool starts: new threads inherit the creating thread's floating-point mode.
    if not torch.set_flush_denormal(True):
        log.debug("this CPU cannot flush denormals; they stay as IEEE arithmetic makes them")
    if threads > 0:
        # Oversubscribed cores make torch's OpenMP threads spin: 10x slower steps seen on a busy 2-core machine.
        torch.set_num_threads(threads)
    keep_freed_memory()
