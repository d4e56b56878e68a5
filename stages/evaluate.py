"""DVC stage `evaluate`: MPJPE (21 and 20 joints), PD, IV and C-IoU of the fitted hands ->
metrics/eval.json.

Scores the ``full``, ``init_only`` and ``baseline`` fits of each of ``evaluate.splits``
(data/fits) and those of the paper's Table 1 methods (data/baseline_fits/{toch,manipnet,grip})
against the ground-truth meshes (:mod:`model.scoring`), overall and per object, each
variant against ``full`` with a paired bootstrap interval (``minus_full``). Both default
splits are held-out objects: ``val`` is where every choice (weights, epochs, sizes) is made,
``test`` is for the final results only. metrics/eval.json holds one
:func:`model.scoring.summary` per split, keyed by split (``dvc metrics show`` lists
``val.full.mpjpe_mm``, ``test.full.mpjpe_mm``, ...). reports/segment_scores.json keeps, per
split, variant and segment, each metric's sum and count over frames
(:func:`model.scoring.segment_sums`): what a paired interval against another run's scores
needs (``make tables``, Table 3). The pictures of the fits are the ``render`` stage's.
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass
from pathlib import Path

import torch

from model.baselines.common import METHODS
from model.predictions import VARIANTS
from model.scoring import score_split, segment_sums, summary
from pipeline.atomic import atomic_write_text
from pipeline.errors import exit_process
from pipeline.hand.model_file import read_hand_model
from pipeline.parallel import parallel_params
from pipeline.params import dataclass_params, hand_model_path, ParamsError, section
from stages.stage import run_stage

FRAMES_DIR = Path("data/frames")
FITS_DIR = Path("data/fits")
BASELINE_FITS = Path("data/baseline_fits")
METRICS = Path("metrics/eval.json")
SEGMENT_SCORES = Path("reports/segment_scores.json")


@dataclass(frozen=True)
class EvaluateParams:
    """params.yaml ``evaluate``: splits scored (each needs data/fits/{split}.parquet),
    iv_pitch (m), methods (the Table 1 baselines scored beside GEARS, each from
    data/baseline_fits/<method>), workers (processes, one object's segments each), threads
    (torch, per process), given_shape (every method given each segment's true shape: read by
    the predict, fit_mano and fit_baseline stages, :func:`model.inference_params.benchmark_given_shape`;
    recorded here in each split's scores)."""

    splits: tuple[str, ...] = ("val", "test")
    iv_pitch: float = 0.005
    methods: tuple[str, ...] = METHODS
    workers: int = 2
    threads: int = 1
    given_shape: bool = True


def run(params: dict, timings: dict) -> dict:
    cfg = dataclass_params(EvaluateParams, section(params, "evaluate"), "evaluate")
    parallel = parallel_params(params)
    torch.set_num_threads(cfg.threads)
    hand_data = read_hand_model(hand_model_path(params))
    if not cfg.splits or len(set(cfg.splits)) != len(cfg.splits):
        raise ParamsError(f"params.yaml: evaluate.splits must name at least one split, none twice, got {list(cfg.splits)}")
    if not set(cfg.methods) <= set(METHODS) or len(set(cfg.methods)) != len(cfg.methods):
        raise ParamsError(f"params.yaml: evaluate.methods must be distinct names among {list(METHODS)}, "
                          f"got {list(cfg.methods)}")
    out: dict = {}
    segments: dict = {}
    for split in cfg.splits:
        t0 = time.perf_counter()
        fits = FITS_DIR / f"{split}.parquet"
        scores = score_split(hand_data, FRAMES_DIR, [fits] + [BASELINE_FITS / m / f"{split}.parquet" for m in cfg.methods],
                             split, cfg.iv_pitch, VARIANTS + cfg.methods, workers=cfg.workers, threads=cfg.threads,
                             parallel=parallel)
        out[split] = {**summary(scores), "iv_pitch_m": cfg.iv_pitch, "given_shape": cfg.given_shape}
        segments[split] = {v: segment_sums(scores, v) for v in dict.fromkeys(scores["variant"])}
        timings[split] = round(time.perf_counter() - t0, 1)
    atomic_write_text(SEGMENT_SCORES, json.dumps(segments, sort_keys=True) + "\n")
    return out


def main() -> int:
    return run_stage("evaluate", run, METRICS)


if __name__ == "__main__":
    exit_process(main())
