"""pipeline.parallel.map_jobs and model.predictions.map_segment_groups."""

import os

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
