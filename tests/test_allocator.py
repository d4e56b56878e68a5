"""pipeline.allocator: glibc keeps freed heap memory for the next allocations, in a stage's
process and in its pools' workers; counted in minor page faults (each first touch of a page
the kernel hands out), against the default allocator in a fresh process."""

from __future__ import annotations

import platform
import subprocess
import sys
from pathlib import Path

import pytest

from pipeline.parallel import map_jobs

ROOT = Path(__file__).resolve().parents[1]
PAGES = 20 * (1 << 20) // 4096  # the 4 KiB pages of one round's 20 MiB

pytestmark = pytest.mark.skipif(not sys.platform.startswith("linux") or platform.libc_ver()[0] != "glibc",
                                reason="glibc's allocator only")

PATTERN = """
import resource
import numpy as np

def faults_per_round(rounds=5):
    '''Minor page faults of each round of: 20 blocks of 1 MiB allocated, every page written, all freed.'''
    counts = []
    for _ in range(rounds):
        before = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
        blocks = [np.ones(1 << 18, np.float32) for _ in range(20)]
        del blocks
        counts.append(resource.getrusage(resource.RUSAGE_SELF).ru_minflt - before)
    return counts
"""


def faults_after_first_round(_job: object) -> list:
    """A pool job: the faults of rounds 2-5 of PATTERN in this worker."""
    scope: dict = {}
    exec(PATTERN, scope)
    return [scope["faults_per_round"]()[1:]]


def _rounds_in_fresh_process(keep: bool) -> list[int]:
    setup = "from pipeline.allocator import keep_freed_memory\nassert keep_freed_memory()\n" if keep else ""
    code = setup + PATTERN + "\nprint(faults_per_round())\n"
    done = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    return [int(n) for n in done.stdout.strip().strip("[]").split(",")]


def test_freed_blocks_are_reused_without_new_page_faults():
    default, kept = _rounds_in_fresh_process(False), _rounds_in_fresh_process(True)
    # the default allocator gives the 20 MiB back to the kernel after each round: every page faults again
    assert all(n >= PAGES // 2 for n in default[1:]), default
    # kept: only the first round touches new pages
    assert kept[0] >= PAGES // 2 and all(n < PAGES // 50 for n in kept[1:]), kept


def test_pool_workers_keep_freed_memory_too():
    rows = map_jobs(faults_after_first_round, [0, 1], workers=2, desc="faults", unit="job", sizes=[1, 1])
    assert len(rows) == 2
    assert all(n < PAGES // 50 for counts in rows for n in counts), rows
