"""DVC stage `fit_baseline@METHOD`: MANO fitted to a Table 1 baseline's joints -> data/baseline_fits/METHOD/.

The same fit as GEARS's (stage ``fit_mano``, params ``fit_mano``: one shape and per-frame
poses, the hand kept out of the object) of the joints in data/baseline_predictions/METHOD,
for every split there; with ``evaluate.given_shape`` every fit holds the segment's true shape,
as GEARS's does. Writes ``{split}.parquet`` (the layout of data/fits, variant =
METHOD) and metrics/fit_baseline/METHOD.json (the fit's joint error per split).
"""

from __future__ import annotations

import time
from pathlib import Path

import torch

from model.device import resolve_device
from model.inference_params import benchmark_given_shape, inference_params
from model.predictions import check_predictions_hand, fit_split
from pipeline.atomic import atomic_dir
from pipeline.data.feature_cache import CacheError
from pipeline.errors import exit_process
from pipeline.hand.layer import load_hand_model
from pipeline.parallel import parallel_params
from pipeline.params import hand_model_path
from model.baselines.common import METHODS
from stages.foreach import run_stage

FRAMES_DIR = Path("data/frames")


def run(params: dict, timings: dict, method: str) -> dict:
    fit = inference_params(params).fit
    parallel = parallel_params(params)
    resolve_device(fit.device, "fit_mano")
    torch.set_num_threads(fit.threads)
    hand_path = hand_model_path(params)
    hand = load_hand_model(hand_path)
    pred_dir = Path(f"data/baseline_predictions/{method}")
    splits = sorted(p.stem for p in pred_dir.glob("*.parquet"))
    if not splits:
        raise CacheError(f"{pred_dir}: no predictions (run predict_baseline@{method})")
    for split in splits:
        check_predictions_hand(pred_dir / f"{split}.parquet", hand_path, "params.yaml: hand.model_path")
    given_shape = benchmark_given_shape(params)
    summary: dict = {}
    with atomic_dir(Path(f"data/baseline_fits/{method}")) as tmp:
        for split in splits:
            t0 = time.perf_counter()
            stats = fit_split(hand, FRAMES_DIR, pred_dir / f"{split}.parquet", split, None, tmp / f"{split}.parquet",
                              fit, workers=fit.workers, parallel=parallel, variants=(method,), given_shape=given_shape)
            summary[split] = round(float((stats["fit_error_mm"] * stats["frames"]).sum() / stats["frames"].sum()), 3)
            timings[split] = round(time.perf_counter() - t0, 1)
    return {"fit_error_mm": summary}


def main() -> int:
    return run_stage("fit_baseline", run, Path("metrics/fit_baseline/{item}.json"), METHODS)


if __name__ == "__main__":
    exit_process(main())
