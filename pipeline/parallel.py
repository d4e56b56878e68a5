"""Fanning work out over processes with a progress bar."""

from __future__ import annotations

import multiprocessing as mp
from typing import Callable, Iterable, Sequence

from tqdm import tqdm


def _set_torch_threads(threads: int) -> None:
    import torch  # only the workers of torch jobs pay for the import

    torch.set_num_threads(threads)


def map_jobs(work: Callable[[object], list], jobs: Sequence, workers: int, desc: str, unit: str,
             sizes: Iterable[int], torch_threads: int | None = None) -> list:
    """Concatenated results of ``work(job)`` (each a list) over jobs, in ``workers``
    spawned processes (in-process when workers <= 1). ``sizes``: items each job yields,
    for the progress bar. ``torch_threads``: torch's thread count in each worker process
    (the caller's own setting is left alone in-process). Results come in completion order;
    callers sort them."""
    sizes = list(sizes)
    rows: list = []
    with tqdm(total=sum(sizes), desc=desc, unit=unit) as bar:
        if workers <= 1:
            for job, size in zip(jobs, sizes):
                rows += work(job)
                bar.update(size)
        else:
            init = (_set_torch_threads, (torch_threads,)) if torch_threads else (None, ())
            with mp.get_context("spawn").Pool(workers, *init) as pool:
                for res in pool.imap_unordered(work, jobs):
                    rows += res
                    bar.update(len(res))
    return rows
