"""``gears bench pools``: what starting the per-sequence stages' process pools costs.

A stage holds torch, open3d and trimesh, then opens one pool per split or per step (fit_mano
two, evaluate four, size_benchmark about six). Each fresh interpreter below does the same: it
imports them, then opens ``pools`` pools of ``workers`` processes in a row, each running one
small job per worker that uses the three libraries. Timed per pool, with the pipeline's start
method (:func:`pipeline.parallel.pool_context`: the preloaded fork server) beside ``spawn``
(every worker imports the libraries itself) in the same run.
"""

from __future__ import annotations

import json
import statistics
import subprocess
import sys
import time

METHODS = ("spawn", "pipeline")


def _job(seed: int) -> float:
    """A worker's small job: the three libraries each do a little."""
    import numpy as np
    import open3d as o3d
    import torch
    import trimesh

    points = np.random.default_rng(seed).random((256, 3))
    tree = o3d.geometry.KDTreeFlann(o3d.geometry.PointCloud(o3d.utility.Vector3dVector(points)))
    _, idx, _ = tree.search_knn_vector_3d(points[0], 4)
    return float(torch.as_tensor(points[list(idx)]).sum()) + float(trimesh.creation.box().volume)


def _child(method: str, pools: int, workers: int) -> list[float]:
    """In a fresh interpreter: the stage's imports, then ``pools`` pools in a row -> seconds each."""
    import multiprocessing as mp

    import open3d  # noqa: F401  (a stage's process holds these before its first pool)
    import torch  # noqa: F401
    import trimesh  # noqa: F401

    from pipeline.parallel import pool_context

    seconds = []
    for i in range(pools):
        ctx = mp.get_context("spawn") if method == "spawn" else pool_context(_job)
        start = time.perf_counter()
        with ctx.Pool(workers) as pool:
            pool.map(_job, range(i * workers, (i + 1) * workers))
        seconds.append(time.perf_counter() - start)
    return seconds


def run_pool_bench(pools: int = 4, workers: int = 2, repeats: int = 2) -> dict[str, list[list[float]]]:
    """Each method ``repeats`` times (alternating, each in a fresh interpreter) -> method ->
    per-run lists of seconds per pool; prints the figures and the ratio of the totals."""
    runs: dict[str, list[list[float]]] = {m: [] for m in METHODS}
    for _ in range(repeats):
        for method in METHODS:
            out = subprocess.run([sys.executable, "-m", "gears.bench.pools", method, str(pools), str(workers)],
                                 capture_output=True, text=True, check=True)
            runs[method].append(json.loads(out.stdout.strip().splitlines()[-1]))
    print(f"{pools} pools of {workers} workers in a row, after a stage's imports (seconds; median of {repeats} runs)")
    totals = {}
    for method, seconds in runs.items():
        per_pool = [statistics.median(run[i] for run in seconds) for i in range(pools)]
        totals[method] = statistics.median(sum(run) for run in seconds)
        print(f"  {method:9s} first pool {per_pool[0]:6.2f}   each later pool {statistics.median(per_pool[1:] or [0]):6.2f}"
              f"   all {totals[method]:6.2f}")
    print(f"  spawn / pipeline (all pools): {totals['spawn'] / totals['pipeline']:.1f}x")
    return runs


if __name__ == "__main__":
    print(json.dumps(_child(sys.argv[1], int(sys.argv[2]), int(sys.argv[3]))))
