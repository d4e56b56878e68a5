"""DVC stage `evaluate`: MPJPE, PD, IV and C-IoU of the fitted hands -> metrics/eval.json.

Scores the ``full``, ``init_only`` and ``baseline`` fits of ``evaluate.split`` (test: unseen
objects) against the ground-truth meshes (:mod:`model.scoring`), overall and per object,
and renders ground truth beside each variant for a few sequences under plots/predict/.
"""

from __future__ import annotations

import json
import logging
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import torch

from model.scoring import render_sequences, score_split, summary
from pipeline.atomic import atomic_dir, atomic_write_text
from pipeline.hand.model_file import read_hand_model
from pipeline.params import dataclass_params, load_params, section
from pipeline.errors import run_command

FRAMES_DIR = Path("data/frames")
FITS_DIR = Path("data/fits")
METRICS = Path("metrics/eval.json")
PLOTS = Path("plots/predict")
log = logging.getLogger("stages.evaluate")


@dataclass(frozen=True)
class EvaluateParams:
    """params.yaml ``evaluate``: split scored, iv_pitch (m), render_sequences (segments of
    distinct objects drawn), render_frames (frames drawn per segment), workers (processes,
    one object's segments each), threads (torch, per process)."""

    split: str = "test"
    iv_pitch: float = 0.005
    render_sequences: int = 3
    render_frames: int = 2
    workers: int = 1
    threads: int = 1


def main() -> int:
    logging.basicConfig(level=logging.INFO, format="%(name)s: %(message)s")
    params = load_params()
    cfg = dataclass_params(EvaluateParams, params.get("evaluate", {}) or {}, "evaluate")
    torch.set_num_threads(cfg.threads)
    hand_data = read_hand_model(section(params, "hand")["model_path"])
    fits = FITS_DIR / f"{cfg.split}.parquet"
    start = time.perf_counter()
    scores = score_split(hand_data, FRAMES_DIR, fits, cfg.split, cfg.iv_pitch, workers=cfg.workers,
                         threads=cfg.threads)
    out = summary(scores)
    out.update(split=cfg.split, iv_pitch_m=cfg.iv_pitch, seconds=round(time.perf_counter() - start, 1))
    atomic_write_text(METRICS, json.dumps(out, indent=2) + "\n")
    with atomic_dir(PLOTS) as tmp:
        render_sequences(hand_data, FRAMES_DIR, fits, tmp, cfg.split, cfg.render_sequences, cfg.render_frames)
    log.info("%s", json.dumps({k: out[k] for k in ("full", "init_only", "baseline") if k in out}))
    return 0


if __name__ == "__main__":
    sys.exit(run_command(main, "stages.evaluate"))
