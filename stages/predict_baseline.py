"""DVC stage `predict_baseline@METHOD`: a Table 1 baseline's joints on the held-out splits ->
data/baseline_predictions/METHOD/.

For every split of ``predict.splits`` (the splits GEARS predicts): the trained method
(models/baselines/METHOD.pt) on each segment's cached features and the given wrist
trajectory and object (its ``predict``, :mod:`model.baselines`). Writes ``{split}.parquet``
in the layout of data/predictions (variant = METHOD, world joints) and
metrics/predict_baseline/METHOD.json (the joints' MPJPE per split, before any MANO fit).
"""

from __future__ import annotations

import time
from pathlib import Path

import torch

from model.baselines.common import load_baseline
from model.baselines.runs import predict_split
from model.baselines.settings import method_params
from model.inference_params import inference_params
from pipeline.atomic import atomic_dir
from pipeline.errors import exit_process
from pipeline.params import hand_model_path
from model.baselines.common import METHODS
from stages.foreach import run_stage

# A run's item names its method's package, model.baselines.<item>, imported when the stage runs
# it (model.baselines.method_module); tests/import_graph.py lists that package in the item's deps.
ITEM_PACKAGE = "model.baselines"

FRAMES_DIR = Path("data/frames")
CUBE_DIR = Path("data/cube")
FEATURES_ROOT = Path("data/baseline_features")


def run(params: dict, timings: dict, method: str) -> dict:
    p = method_params(params, method)
    splits = inference_params(params).predict.splits
    torch.set_num_threads(max(1, int(getattr(p, "threads", 1))))
    model, _ = load_baseline(Path(f"models/baselines/{method}.pt"), method)
    summary: dict = {}
    with atomic_dir(Path(f"data/baseline_predictions/{method}")) as tmp:
        for split in splits:
            t0 = time.perf_counter()
            stats = predict_split(method, model, p, hand_model_path(params), FRAMES_DIR, CUBE_DIR,
                                  FEATURES_ROOT / method, split, tmp / f"{split}.parquet")
            w = stats["frames"] / stats["frames"].sum()
            summary[split] = {"segments": int(len(stats)), "frames": int(stats["frames"].sum()),
                              "network_mpjpe_mm": round(float((stats["mpjpe_mm"] * w).sum()), 3)}
            timings[split] = round(time.perf_counter() - t0, 1)
    return summary


def main() -> int:
    return run_stage("predict_baseline", run, Path("metrics/predict_baseline/{item}.json"), METHODS)


if __name__ == "__main__":
    exit_process(main())
