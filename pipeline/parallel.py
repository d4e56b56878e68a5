"""Fanning work out over processes with a progress bar: the one fan-out of the per-sequence
stages (synthesis, frames, sensors, fitting, evaluation).

Two backends (params.yaml ``parallel``, :class:`ParallelParams`): ``process`` (a pool of
``workers`` processes on this machine, or in-process) and ``ray`` (one Ray task per job, on
a local Ray instance or a cluster; the optional extra ``pip install 'gears[ray]'``).
Callers sort the results, so every backend writes the same bytes.

The pools' processes come from a fork server (where the platform has one): a clean process,
started with a stage's first pool, that imports the heavy libraries (:data:`PRELOAD`) once
and forks every worker of every later pool from there. A spawned worker imported them
itself, a few seconds per pool; plain ``fork`` of the stage's process would skip that too,
but a child forked after torch's OpenMP threads ran hangs in its first parallel op.
"""

from __future__ import annotations

import importlib.util
import logging
import multiprocessing as mp
from dataclasses import dataclass
from typing import Any, Callable, Iterable, Sequence

from tqdm import tqdm

from pipeline.allocator import keep_freed_memory
from pipeline.errors import UserError
from pipeline.params import dataclass_params

BACKENDS = ("process", "ray")
# imported once by the fork server, so the pools' workers start with them loaded
PRELOAD = ("numpy", "pandas", "pyarrow", "torch", "trimesh", "open3d")
RAY_MISSING = "parallel.backend is ray but ray is not installed: pip install 'gears[ray]'"


class ParallelError(UserError, RuntimeError):
    """The ray backend asked for without ray installed."""


@dataclass(frozen=True)
class ParallelParams:
    """params.yaml ``parallel``: backend (``process``: each stage's ``workers``
    processes on this machine | ``ray``: every job a Ray task, as many at once as the Ray
    cluster has CPUs; a stage's ``workers`` is then not used); ray_address (``ray``: null
    starts a local Ray instance for the stage and stops it after, ``auto`` joins the cluster
    this machine belongs to, ``ray://host:10001`` a remote one)."""

    backend: str = "process"
    ray_address: str | None = None

    def __post_init__(self) -> None:
        if self.backend not in BACKENDS:
            raise ValueError(f"parallel.backend must be one of {', '.join(BACKENDS)}, got {self.backend!r}")
        if self.backend == "ray" and importlib.util.find_spec("ray") is None:
            raise ValueError(RAY_MISSING)


def parallel_params(params: dict[str, Any], source: str = "params.yaml") -> ParallelParams:
    """The ``parallel`` section of a params.yaml dict (the defaults when it has none)."""
    return dataclass_params(ParallelParams, params.get("parallel") or {}, "parallel", source)


def _init_worker(torch_threads: int | None) -> None:
    """A pool worker's (or Ray task's) set-up: glibc's allocator as in the stage's own
    process (:func:`pipeline.allocator.keep_freed_memory`), and torch's thread count."""
    keep_freed_memory()
    if torch_threads:
        import torch  # only the workers of torch jobs pay for the import

        torch.set_num_threads(torch_threads)


def _work_module(work: Callable) -> str | None:
    """The module a job callable (function, functools.partial or callable object) comes from."""
    func = getattr(work, "func", work)
    module = getattr(func, "__module__", None) or type(func).__module__
    return None if module in ("__main__", "builtins") else module


def pool_context(work: Callable | None = None) -> mp.context.BaseContext:
    """The start method of the pools: the fork server, preloaded with :data:`PRELOAD` and
    the module of ``work`` (only the first pool of a process starts the server, so only its
    preload list counts), or ``spawn`` where there is no fork server (Windows)."""
    if "forkserver" not in mp.get_all_start_methods():
        return mp.get_context("spawn")
    ctx = mp.get_context("forkserver")
    module = None if work is None else _work_module(work)
    ctx.set_forkserver_preload([*PRELOAD, *([module] if module else [])])
    return ctx


def map_jobs(work: Callable[[object], list], jobs: Sequence, workers: int, desc: str, unit: str,
             sizes: Iterable[int], torch_threads: int | None = None,
             parallel: ParallelParams = ParallelParams()) -> list:
    """Concatenated results of ``work(job)`` (each a list) over jobs, in ``workers``
    processes (:func:`pool_context`; in-process when workers <= 1), or as Ray tasks with
    ``parallel.backend`` ray (:func:`_map_ray`). ``sizes``: items each job yields, for the
    progress bar. ``torch_threads``: torch's thread count in each worker process (the
    caller's own setting is left alone in-process). Results come in completion order;
    callers sort them."""
    sizes = list(sizes)
    if parallel.backend == "ray":
        return _map_ray(work, jobs, sizes, desc, unit, torch_threads, parallel.ray_address)
    rows: list = []
    with tqdm(total=sum(sizes), desc=desc, unit=unit) as bar:
        if workers <= 1:
            for job, size in zip(jobs, sizes):
                rows += work(job)
                bar.update(size)
        else:
            with pool_context(work).Pool(workers, _init_worker, (torch_threads,)) as pool:
                for res in pool.imap_unordered(work, jobs):
                    rows += res
                    bar.update(len(res))
    return rows


def _ray_task(work: Callable[[object], list], job: object, torch_threads: int | None) -> list:
    _init_worker(torch_threads)
    return work(job)


def _map_ray(work: Callable[[object], list], jobs: Sequence, sizes: list[int], desc: str, unit: str,
             torch_threads: int | None, address: str | None) -> list:
    """:func:`map_jobs` on Ray: one task per job (``torch_threads`` CPUs each, 1 when None),
    on the running Ray instance if there is one (it is left running), else on the one
    ``ray.init(address)`` starts or joins (shut down after)."""
    try:
        import ray
    except ImportError:
        raise ParallelError(RAY_MISSING) from None
    started = not ray.is_initialized()
    if started:
        ray.init(address=address, include_dashboard=False, logging_level=logging.WARNING)
    try:
        task = ray.remote(num_cpus=torch_threads or 1)(_ray_task)
        shared = ray.put(work)  # the work object (contexts, tables) sent once, not once per job
        pending = {task.remote(shared, job, torch_threads): size for job, size in zip(jobs, sizes)}
        rows: list = []
        with tqdm(total=sum(sizes), desc=desc, unit=unit) as bar:
            while pending:
                done, _ = ray.wait(list(pending), num_returns=1)
                for ref in done:
                    rows += ray.get(ref)
                    bar.update(pending.pop(ref))
        return rows
    finally:
        if started:
            ray.shutdown()
