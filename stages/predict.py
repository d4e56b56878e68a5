"""DVC stage `predict`: the networks' joints on the held-out splits -> data/predictions/.

For every segment of ``predict.splits`` (test and val): the Joint Initialization Network on
the cached cube crops (data/cube, the first ``predict.cube_points``, as in training) and
trajectory features (data/frames), then the sphere sensor at the initialized joints and the
Joint Displacement Network (:meth:`model.inference.GearsPredictor.network_joints`). Writes
``data/predictions/{split}.parquet`` (variants ``full`` and ``init_only``, world joints) and
metrics/predict.json (the network joints' MPJPE before any MANO fit, seconds).
"""

from __future__ import annotations

import json
import logging
import sys
import time
from pathlib import Path

import torch

from model.inference import GearsPredictor, inference_params
from model.model_io import load_model
from model.predictions import predict_split
from pipeline.atomic import atomic_dir, atomic_write_text
from pipeline.hand.layer import load_hand_model
from pipeline.params import load_params, section
from pipeline.errors import run_command

FRAMES_DIR = Path("data/frames")
CUBE_DIR = Path("data/cube")
INIT_MODEL = Path("models/init.pt")
DISP_MODEL = Path("models/disp.pt")
OUT_DIR = Path("data/predictions")
METRICS = Path("metrics/predict.json")
log = logging.getLogger("stages.predict")


def main() -> int:
    logging.basicConfig(level=logging.INFO, format="%(name)s: %(message)s")
    params = load_params()
    cfg = inference_params(params)
    torch.set_num_threads(cfg.predict.threads)
    hand = load_hand_model(section(params, "hand")["model_path"])
    predictor = GearsPredictor(load_model(INIT_MODEL), load_model(DISP_MODEL), hand, cfg)
    summary: dict = {}
    start = time.perf_counter()
    with atomic_dir(OUT_DIR) as tmp:
        for split in cfg.predict.splits:
            t0 = time.perf_counter()
            stats = predict_split(predictor, FRAMES_DIR, CUBE_DIR, split, tmp / f"{split}.parquet",
                                  cfg.predict.cube_points)
            w = stats["frames"] / stats["frames"].sum()
            summary[split] = {"segments": int(len(stats)), "frames": int(stats["frames"].sum()),
                              "network_mpjpe_mm": {v: round(float((stats[f"{v}_mpjpe_mm"] * w).sum()), 3)
                                                   for v in ("full", "init_only")},
                              "seconds": round(time.perf_counter() - t0, 1)}
    summary["seconds"] = round(time.perf_counter() - start, 1)
    atomic_write_text(METRICS, json.dumps(summary, indent=2) + "\n")
    log.info("%s", json.dumps(summary))
    return 0


if __name__ == "__main__":
    sys.exit(run_command(main, "stages.predict"))
