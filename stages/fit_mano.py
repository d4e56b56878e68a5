"""DVC stage `fit_mano`: MANO fitted to the predicted joints -> data/fits/.

For every split of data/predictions: per-frame poses (and, not given the shape, one shape)
fitted to the ``full`` and ``init_only`` joints (params ``fit_mano``; the hand kept out of the
segment's object by the penetration term), and the trivial ``baseline`` (the mean training
``hand_pose`` of data/frames, placed at the given wrist with the given global orientation).
With ``evaluate.given_shape`` every fit holds the segment's true shape and the baseline is
built with it; otherwise each fit fits one shape and the baseline has the zero shape. The
hand (hand.model_path) must be the one the networks were trained with (the predictions record
its sha256). Writes ``data/fits/{split}.parquet`` (MANO params + fitted joints; vertices are
rebuilt from the params, see :mod:`model.predictions`) and metrics/fit_mano.json.
"""

from __future__ import annotations

import time
from pathlib import Path

import torch

from model.device import resolve_device
from model.inference_params import benchmark_given_shape, inference_params
from model.predictions import check_predictions_hand, fit_split, mean_train_pose
from pipeline.atomic import atomic_dir
from pipeline.data.feature_cache import CacheError
from pipeline.errors import exit_process
from pipeline.hand.layer import load_hand_model
from pipeline.parallel import parallel_params
from pipeline.params import hand_model_path
from stages.stage import run_stage

FRAMES_DIR = Path("data/frames")
PRED_DIR = Path("data/predictions")
OUT_DIR = Path("data/fits")
METRICS = Path("metrics/fit_mano.json")


def run(params: dict, timings: dict) -> dict:
    fit = inference_params(params).fit
    parallel = parallel_params(params)
    resolve_device(fit.device, "fit_mano")  # cuda without a GPU is refused here, before the workers start
    torch.set_num_threads(fit.threads)
    hand_path = hand_model_path(params)
    hand = load_hand_model(hand_path)
    splits = sorted(p.stem for p in PRED_DIR.glob("*.parquet"))
    if not splits:
        raise CacheError(f"{PRED_DIR}: no predictions (run the predict stage)")
    for split in splits:
        check_predictions_hand(PRED_DIR / f"{split}.parquet", hand_path, "params.yaml: hand.model_path")
    mean_pose = mean_train_pose(FRAMES_DIR)
    given_shape = benchmark_given_shape(params)
    summary: dict = {}
    with atomic_dir(OUT_DIR) as tmp:
        for split in splits:
            t0 = time.perf_counter()
            stats = fit_split(hand, FRAMES_DIR, PRED_DIR / f"{split}.parquet", split, mean_pose,
                              tmp / f"{split}.parquet", fit, workers=fit.workers, parallel=parallel,
                              given_shape=given_shape)
            summary[split] = {v: round(float((g["fit_error_mm"] * g["frames"]).sum() / g["frames"].sum()), 3)
                              for v, g in stats.groupby("variant")}
            timings[split] = round(time.perf_counter() - t0, 1)
    return {"fit_error_mm": summary}


def main() -> int:
    return run_stage("fit_mano", run, METRICS)


if __name__ == "__main__":
    exit_process(main())
