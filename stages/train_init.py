"""DVC stage `train_init`: the Joint Initialization Network -> models/init.pt.

Trains on the train windows of data/frames + data/cube (params ``train_init``), validates on
val every epoch, logs to dvclive/train_init (loss curves for `dvc plots show`, the last
epoch's losses for `dvc exp show`), checkpoints every epoch under models/checkpoints/ (a
killed run resumes there), and writes metrics/train_init.json (time, windows).
"""

from __future__ import annotations

import json
import logging
import sys
import time
from pathlib import Path

from model.model_io import save_model
from model.training import InitTrainParams, train_init_net
from pipeline.atomic import atomic_write_text
from pipeline.params import dataclass_params, load_params, section

FRAMES_DIR = Path("data/frames")
CUBE_DIR = Path("data/cube")
MODEL = Path("models/init.pt")
RUN_DIR = Path("models/checkpoints/train_init")
LIVE_DIR = Path("dvclive/train_init")
METRICS = Path("metrics/train_init.json")
log = logging.getLogger("stages.train_init")


def main() -> int:
    logging.basicConfig(level=logging.INFO, format="%(name)s: %(message)s")
    cfg = dataclass_params(InitTrainParams, section(load_params(), "train_init"), "train_init")
    start = time.perf_counter()
    result = train_init_net(FRAMES_DIR, CUBE_DIR, cfg, RUN_DIR, live_dir=LIVE_DIR)
    save_model(result.model, MODEL)
    last = result.history[-1]
    summary = {"epochs": len(result.history), "train_loss": last["train/loss"], "val_loss": last.get("val/loss"),
               "seconds": round(time.perf_counter() - start, 1)}
    atomic_write_text(METRICS, json.dumps(summary, indent=2) + "\n")
    log.info("%s", json.dumps(summary))
    return 0


if __name__ == "__main__":
    sys.exit(main())
