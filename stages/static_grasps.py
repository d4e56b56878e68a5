"""DVC stage `static_grasps`: synthetic static grasps in ObMan's meta layout.

Writes data/static_grasps/{split}/meta/{idx:08d}.pkl (object meshes referenced from the
object library) and metrics/static_grasps.json.
"""

from __future__ import annotations

from pathlib import Path

from pipeline.data.synth.static import StaticGraspParams, synthesize_static_grasps
from pipeline.errors import exit_process
from pipeline.parallel import parallel_params
from pipeline.params import dataclass_params, hand_model_path, section
from stages.stage import run_stage

OUT_DIR = Path("data/static_grasps")
METRICS = Path("metrics/static_grasps.json")


def run(params: dict, timings: dict) -> dict:
    cfg = dataclass_params(StaticGraspParams, section(params, "static_grasps"), "static_grasps")
    rows = synthesize_static_grasps("data/objects", hand_model_path(params), OUT_DIR, cfg, parallel_params(params))
    written = rows[rows["written"]]
    summary = {"planned": int(len(rows)), "written": int(len(written)),
               "left_fraction": round(float((written["side"] == "left").mean()), 3) if len(written) else 0.0,
               "closest_mm_median": round(float(written["min_distance_mm"].median()), 3) if len(written) else None,
               "deepest_mm": round(float(-written["min_distance_mm"].min()), 3) if len(written) else None}
    return summary


def main() -> int:
    return run_stage("static_grasps", run, METRICS)


if __name__ == "__main__":
    exit_process(main())
