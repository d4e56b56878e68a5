"""glibc's allocator, set for the stages' many short-lived tensors: :func:`keep_freed_memory`.

By default glibc serves each block over 128 KiB (a threshold it raises as blocks are freed, up
to 32 MiB) with a mapping of its own, and gives the top of the heap back to the kernel once
128 KiB of it are free. A training step allocates and frees tensors of a few hundred KiB to a
few MiB by the hundred, so each step mapped fresh memory, took a page fault for every 4 KiB of
it (the kernel zero-fills each page) and unmapped it again: about 50,000 faults and 0.1 s of
system time per step of the displacement network on 2 cores. With the blocks kept in the heap
and the freed memory kept for the next step, the faults go (docs/experiments.md, 2026-12-21).

Only the allocator's bookkeeping changes, never a value: every tensor is computed by the same
operations in the same order, so the outputs are the same bytes. The price is memory: a
process keeps its peak heap until it exits (a stage's peak, not more).
"""

from __future__ import annotations

import ctypes
import sys

# mallopt(3) parameters (malloc.h)
M_TRIM_THRESHOLD, M_TOP_PAD, M_MMAP_THRESHOLD = -1, -2, -3
MMAP_THRESHOLD = 32 << 20   # bytes: blocks up to this come from the heap (glibc's maximum on 64-bit)
TRIM_THRESHOLD = 2**31 - 1  # bytes of free heap top kept before trimming: in effect, never trim
TOP_PAD = 1 << 30           # bytes: each heap growth reserves this much more address space (not memory)


def keep_freed_memory() -> bool:
    """Set glibc's allocator for this process as the module docstring says (its forked
    children inherit it). Returns True when set; False where the C library is not glibc
    (macOS, musl), which keeps its own allocator."""
    if not sys.platform.startswith("linux"):
        return False
    try:
        libc = ctypes.CDLL("libc.so.6")
        mallopt = libc.mallopt
    except (OSError, AttributeError):
        return False
    mallopt.argtypes, mallopt.restype = (ctypes.c_int, ctypes.c_int), ctypes.c_int
    return all(mallopt(param, value) == 1 for param, value in
               ((M_MMAP_THRESHOLD, MMAP_THRESHOLD), (M_TRIM_THRESHOLD, TRIM_THRESHOLD), (M_TOP_PAD, TOP_PAD)))
