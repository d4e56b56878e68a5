"""pipeline.parallel.map_jobs and model.predictions.map_segment_groups."""

import os
import signal
import subprocess
import sys
from pathlib import Path

import pandas as pd
import torch

from model.predictions import map_segment_groups
from pipeline.parallel import map_jobs


def _threads_and_pid(job: int) -> list[tuple[int, int, int]]:
    return [(job, torch.get_num_threads(), os.getpid())]


def _positions(rows: list[int]) -> list[tuple[int, str]]:
    return [(i, f"row{i}") for i in rows]


def test_workers_get_the_torch_threads_asked_for_and_the_caller_keeps_its_own():
    before = torch.get_num_threads()
    rows = map_jobs(_threads_and_pid, [0, 1, 2], 2, "test", "job", [1, 1, 1], torch_threads=1)
    assert sorted(r[0] for r in rows) == [0, 1, 2]
    assert {r[1] for r in rows} == {1}
    assert os.getpid() not in {r[2] for r in rows}       # they ran in worker processes
    assert torch.get_num_threads() == before
    serial = map_jobs(_threads_and_pid, [0, 1], 1, "test", "job", [1, 1], torch_threads=1)
    assert [r[0] for r in serial] == [0, 1] and {r[2] for r in serial} == {os.getpid()}
    assert {r[1] for r in serial} == {before}             # in-process: the caller's setting stays


def test_segment_groups_come_back_in_segment_order_for_any_worker_count():
    # objects interleaved, so the groups' order differs from the segments' order
    seqs = pd.DataFrame({"object": ["a", "b", "a", "c", "b", "a"], "mirrored": [False, False, False, False, True, False]})
    expected = [(i, f"row{i}") for i in range(6)]
    assert map_segment_groups(_positions, seqs, 1, "test") == expected
    assert map_segment_groups(_positions, seqs, 2, "test", threads=1) == expected


def _parent_pid(job: int) -> list[tuple[int, int]]:
    return [(job, os.getppid())]


def test_every_pool_of_a_process_forks_its_workers_from_one_server():
    """The workers are children of the fork server (one per process, started by the first
    pool), not of the caller: later pools skip the imports a spawned worker does itself."""
    first = map_jobs(_parent_pid, [0, 1], 2, "test", "job", [1, 1])
    second = map_jobs(_parent_pid, [2, 3], 2, "test", "job", [1, 1])
    parents = {p for _, p in first + second}
    assert len(parents) == 1 and os.getpid() not in parents


def _parallel_sum(job: int) -> list[float]:
    a = torch.ones(512, 512)
    return [float((a @ a).sum())]


def test_workers_run_parallel_torch_ops_after_the_caller_did():
    """A worker forked straight from a caller whose OpenMP threads had run hangs in its first
    parallel op; the fork server's workers do not (a subprocess, so a hang fails the test)."""
    script = ("import torch\n"
              "from pipeline.parallel import map_jobs\n"
              "from tests.test_parallel import _parallel_sum\n"
              "if __name__ == '__main__':\n"
              "    torch.set_num_threads(2)\n"
              "    a = torch.ones(1024, 1024); (a @ a).sum()\n"
              "    print(map_jobs(_parallel_sum, [0, 1], 2, 'test', 'job', [1, 1], torch_threads=2))\n")
    proc = subprocess.Popen([sys.executable, "-c", script], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            cwd=Path(__file__).resolve().parents[1], start_new_session=True)
    try:
        out, err = proc.communicate(timeout=180)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)   # the hung workers with it
        proc.communicate()
        raise AssertionError("the pool's workers hung in a parallel torch op") from None
    assert proc.returncode == 0, err
    assert out.strip() == str([512.0 ** 3] * 2)


def test_the_largest_groups_start_first_and_the_results_keep_segment_order():
    """Object groups sorted by their frames (largest first, equal ones in first-seen order):
    in-process, the job order is that order; the results are in segment order either way."""
    seqs = pd.DataFrame({"object": ["a", "b", "c", "b", "d"], "mirrored": [False] * 5, "frames": [10, 30, 50, 30, 10]})
    started = []

    def record(rows):
        started.append(list(rows))
        return _positions(rows)

    assert map_segment_groups(record, seqs, 1, "test") == [(i, f"row{i}") for i in range(5)]
    assert started == [[1, 3], [2], [0], [4]]     # b (60 frames), c (50), then a and d (10 each) as first seen
