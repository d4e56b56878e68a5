"""DVC stage `cube`: the wrist-attached cube sensor over every frame -> data/cube/.

Stores indices into each object's dense surface sample (data/cube/objects.parquet), one row
per frame of data/frames, and metrics/cube.json (frames, valid fraction, bytes per frame).
"""

from __future__ import annotations

from pathlib import Path

from pipeline.data.sensor_cache import build_cube, cube_params
from pipeline.errors import exit_process
from pipeline.parallel import parallel_params
from stages.stage import run_stage

FRAMES_DIR = Path("data/frames")
OUT_DIR = Path("data/cube")
METRICS = Path("metrics/cube.json")


def run(params: dict, timings: dict) -> dict:
    cfg = cube_params(params)
    stats = build_cube(FRAMES_DIR, OUT_DIR, cfg, parallel_params(params))
    files = list(OUT_DIR.rglob("part-0.parquet"))
    frames = int(stats["frames"].sum())
    summary = {"frames": frames, "segments": int(len(stats)), "valid_fraction": round(float(stats["valid"].sum() / frames), 4),
               "inside_median": float(stats["inside_median"].median()),
               "bytes_per_frame": round(sum(f.stat().st_size for f in files) / frames, 1),
               "center": [round(c, 4) for c in cfg.center], "side": cfg.side}
    return summary


def main() -> int:
    return run_stage("cube", run, METRICS)


if __name__ == "__main__":
    exit_process(main())
