"""DVC stage `fit_mano`: MANO fitted to the predicted joints -> data/fits/.

For every split of data/predictions: one shape and per-frame poses fitted to the ``full`` and
``init_only`` joints (params ``fit_mano``; the hand kept out of the segment's object by the
penetration term), and the trivial ``baseline`` (the mean training
``hand_pose`` of data/frames, zero shape, placed at the given wrist with the given global
orientation). Writes ``data/fits/{split}.parquet`` (MANO params + fitted joints; vertices are
rebuilt from the params, see :mod:`model.predictions`) and metrics/fit_mano.json.
"""

from __future__ import annotations

import json
import logging
import sys
import time
from pathlib import Path

import torch

from model.inference import inference_params
from model.predictions import fit_split, mean_train_pose
from pipeline.atomic import atomic_dir, atomic_write_text
from pipeline.data.feature_cache import CacheError
from pipeline.hand.layer import load_hand_model
from pipeline.params import load_params, section
from pipeline.errors import run_command

FRAMES_DIR = Path("data/frames")
PRED_DIR = Path("data/predictions")
OUT_DIR = Path("data/fits")
METRICS = Path("metrics/fit_mano.json")
log = logging.getLogger("stages.fit_mano")


def main() -> int:
    logging.basicConfig(level=logging.INFO, format="%(name)s: %(message)s")
    params = load_params()
    fit = inference_params(params).fit
    torch.set_num_threads(fit.threads)
    hand = load_hand_model(section(params, "hand")["model_path"])
    splits = sorted(p.stem for p in PRED_DIR.glob("*.parquet"))
    if not splits:
        raise CacheError(f"{PRED_DIR}: no predictions (run the predict stage)")
    mean_pose = mean_train_pose(FRAMES_DIR)
    summary: dict = {}
    start = time.perf_counter()
    with atomic_dir(OUT_DIR) as tmp:
        for split in splits:
            t0 = time.perf_counter()
            stats = fit_split(hand, FRAMES_DIR, PRED_DIR / f"{split}.parquet", split, mean_pose,
                              tmp / f"{split}.parquet", fit, workers=fit.workers)
            summary[split] = {v: round(float((g["fit_error_mm"] * g["frames"]).sum() / g["frames"].sum()), 3)
                              for v, g in stats.groupby("variant")}
            summary[split]["seconds"] = round(time.perf_counter() - t0, 1)
    summary["seconds"] = round(time.perf_counter() - start, 1)
    atomic_write_text(METRICS, json.dumps({"fit_error_mm": summary}, indent=2) + "\n")
    log.info("%s", json.dumps(summary))
    return 0


if __name__ == "__main__":
    sys.exit(run_command(main, "stages.fit_mano"))
