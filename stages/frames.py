"""DVC stage `frames`: canonicalized interaction segments at 30 fps -> data/frames/.

Reads the MoCap root of `data.source` (synthetic: data/raw_mocap; grab: `data.root`) and
the synthesized ObMan sequences, mirrors left hands to right, selects interaction segments
and writes the frames cache (pipeline/data/feature_cache.py) and metrics/frames.json.
"""

from __future__ import annotations

import json
import logging
import sys
import time
from pathlib import Path

from pipeline.atomic import atomic_write_text
from pipeline.data.frames import FrameParams
from pipeline.data.frames_build import build_frames
from pipeline.params import dataclass_params, load_params, section
from pipeline.errors import run_command

OUT_DIR = Path("data/frames")
METRICS = Path("metrics/frames.json")
log = logging.getLogger("stages.frames")


def mocap_root(data: dict) -> str:
    """The MoCap root of ``data.source``: synthetic -> data/raw_mocap; grab, intercap -> data.root."""
    source = data.get("source", "synthetic")
    if source == "synthetic":
        return "data/raw_mocap"
    if source in ("grab", "intercap"):
        return str(data["root"])
    raise SystemExit(f"params.yaml: data.source must be synthetic, grab or intercap, got {source!r}")


def main() -> int:
    logging.basicConfig(level=logging.INFO, format="%(name)s: %(message)s")
    params = load_params()
    cfg = dict(section(params, "frames"))
    workers = int(cfg.pop("workers", 2))
    obman_roots = [str(r) for r in cfg.pop("obman_roots", [])]
    frame_params = dataclass_params(FrameParams, cfg, "frames")
    data = section(params, "data")
    start = time.perf_counter()
    roots = {mocap_root(data): "mocap", **{r: "obman" for r in obman_roots}}
    table = build_frames(roots, section(params, "hand")["model_path"], OUT_DIR,
                         frame_params, workers, skip_bad=bool(data.get("skip_bad", False)),
                         smplx_model_dir=data.get("smplx_model_dir"))
    summary = {"segments": int(len(table)), "frames": int(table["frames"].sum()),
               "per_split": {k: int(v) for k, v in table.groupby("split")["frames"].sum().items()},
               "segments_per_split": {k: int(v) for k, v in table["split"].value_counts().items()},
               "objects": int(table["object"].nunique()), "mirrored_fraction": round(float(table["mirrored"].mean()), 3),
               "obman_frames": int(table.loc[table["origin"] == "obman", "frames"].sum()),
               "seconds": round(time.perf_counter() - start, 1)}
    atomic_write_text(METRICS, json.dumps(summary, indent=2) + "\n")
    log.info("%s", json.dumps(summary))
    return 0


if __name__ == "__main__":
    sys.exit(run_command(main, "stages.frames"))
