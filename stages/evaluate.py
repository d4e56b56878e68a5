"""DVC stage `evaluate`: MPJPE (21 and 20 joints), PD, IV and C-IoU of the fitted hands ->
metrics/eval.json.

Scores the ``full``, ``init_only`` and ``baseline`` fits of each of ``evaluate.splits``
against the ground-truth meshes (:mod:`model.scoring`), overall and per object. Both are
held-out objects: ``val`` is where every choice (weights, epochs, sizes) is made, ``test``
is for the final results only. Each split's :func:`model.scoring.summary` goes to its own
file: metrics/eval.json (test) and metrics/eval_{split}.json for the others
(metrics/eval_val.json). The renders of ground truth beside each variant for a few
sequences under plots/predict/ are of the test split.
"""

from __future__ import annotations

import json
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import torch

from model.scoring import render_sequences, score_split, summary
from pipeline.atomic import atomic_dir, atomic_write_text
from pipeline.hand.model_file import read_hand_model
from pipeline.params import ParamsError, dataclass_params, section
from stages.stage import run_stage

FRAMES_DIR = Path("data/frames")
FITS_DIR = Path("data/fits")
METRICS = Path("metrics/eval.json")      # the test split's; other splits: metrics_file(split)
PLOTS = Path("plots/predict")
PLOT_SPLIT = "test"


def metrics_file(split: str) -> Path:
    """Where the summary of ``split`` goes: metrics/eval.json for test, else metrics/eval_{split}.json."""
    return METRICS if split == "test" else METRICS.with_name(f"eval_{split}.json")


@dataclass(frozen=True)
class EvaluateParams:
    """params.yaml ``evaluate``: splits scored (each needs data/fits/{split}.parquet; test
    among them), iv_pitch (m), render_sequences (test segments of distinct
    objects drawn), render_frames (frames drawn per segment), workers (processes, one
    object's segments each), threads (torch, per process)."""

    splits: tuple[str, ...] = ("val", "test")
    iv_pitch: float = 0.005
    render_sequences: int = 3
    render_frames: int = 2
    workers: int = 2
    threads: int = 1


def run(params: dict, timings: dict) -> dict:
    cfg = dataclass_params(EvaluateParams, section(params, "evaluate"), "evaluate")
    torch.set_num_threads(cfg.threads)
    hand_data = read_hand_model(section(params, "hand")["model_path"])
    if "test" not in cfg.splits or len(set(cfg.splits)) != len(cfg.splits):
        raise ParamsError(f"params.yaml: evaluate.splits must list 'test' (metrics/eval.json and the plots) and no "
                          f"split twice, got {list(cfg.splits)}")
    out: dict = {}
    for split in cfg.splits:
        t0 = time.perf_counter()
        scores = score_split(hand_data, FRAMES_DIR, FITS_DIR / f"{split}.parquet", split, cfg.iv_pitch,
                             workers=cfg.workers, threads=cfg.threads)
        out[split] = {**summary(scores), "split": split, "iv_pitch_m": cfg.iv_pitch}
        timings[split] = round(time.perf_counter() - t0, 1)
        if split != "test":          # the test summary is the stage's own metrics file (run_stage writes it)
            atomic_write_text(metrics_file(split), json.dumps(out[split], indent=2) + "\n")
    with atomic_dir(PLOTS) as tmp:
        render_sequences(hand_data, FRAMES_DIR, FITS_DIR / f"{PLOT_SPLIT}.parquet", tmp, PLOT_SPLIT,
                         cfg.render_sequences, cfg.render_frames)
    return out["test"]


def main() -> int:
    return run_stage("evaluate", run, METRICS)


if __name__ == "__main__":
    sys.exit(main())
