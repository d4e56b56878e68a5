"""DVC stage `static_grasps`: synthetic static grasps in ObMan's meta layout.

Writes data/static_grasps/{split}/meta/{idx:08d}.pkl (object meshes referenced from the
object library) and metrics/static_grasps.json.
"""

from __future__ import annotations

import json
import logging
import sys
import time
from pathlib import Path

from pipeline.atomic import atomic_write_text
from pipeline.data.synth.static import StaticGraspParams, synthesize_static_grasps
from pipeline.params import dataclass_params, load_params, section
from pipeline.errors import run_command

OUT_DIR = Path("data/static_grasps")
METRICS = Path("metrics/static_grasps.json")
log = logging.getLogger("stages.static_grasps")


def main() -> int:
    logging.basicConfig(level=logging.INFO, format="%(name)s: %(message)s")
    params = load_params()
    cfg = dataclass_params(StaticGraspParams, section(params, "static_grasps"), "static_grasps")
    start = time.perf_counter()
    rows = synthesize_static_grasps("data/objects", section(params, "hand")["model_path"], OUT_DIR, cfg)
    written = rows[rows["written"]]
    summary = {"planned": int(len(rows)), "written": int(len(written)), "seconds": round(time.perf_counter() - start, 1),
               "left_fraction": round(float((written["side"] == "left").mean()), 3) if len(written) else 0.0,
               "closest_mm_median": round(float(written["min_distance_mm"].median()), 3) if len(written) else None,
               "deepest_mm": round(float(-written["min_distance_mm"].min()), 3) if len(written) else None}
    atomic_write_text(METRICS, json.dumps(summary, indent=2) + "\n")
    log.info("%s", json.dumps(summary))
    return 0


if __name__ == "__main__":
    sys.exit(run_command(main, "stages.static_grasps"))
