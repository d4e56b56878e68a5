"""DVC stage `train_baseline@METHOD`: a Table 1 baseline trained -> models/baselines/METHOD.pt.

Trains on the train split of data/baseline_features/METHOD (and the frames cache), selects
on val (the method's ``train``, :mod:`model.baselines`), logs the curve to
dvclive/baselines/METHOD, checkpoints under models/checkpoints/baselines/METHOD and writes
metrics/train_baseline/METHOD.json (per training part: epochs, the last epoch's losses, the best val loss).
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import torch

from model.baselines import method_module
from model.baselines.common import BaselineData, feature_settings, save_baseline
from model.baselines.settings import method_params
from pipeline.errors import exit_process
from pipeline.hand.layer import load_hand_model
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
    torch.set_num_threads(max(1, int(getattr(p, "threads", 1))))
    hand = load_hand_model(hand_model_path(params))
    data = BaselineData.load(FRAMES_DIR, CUBE_DIR, FEATURES_ROOT / method, method, hand, feature_settings(p))
    model, history = method_module(method).train(data, p, Path(f"models/checkpoints/baselines/{method}"),
                                                 Path(f"dvclive/baselines/{method}"))
    save_baseline(model, Path(f"models/baselines/{method}.pt"), method, dataclasses.asdict(p), history)
    summary: dict = {"train_segments": len(data.train), "val_segments": len(data.val)}
    for part in dict.fromkeys(h.get("stage", "") for h in history):   # a method may train in parts (GRIP: cnet, rnet)
        rows = [h for h in history if h.get("stage", "") == part]
        out = {"epochs": len(rows), "last": {k: v for k, v in rows[-1].items() if isinstance(v, (int, float))}}
        vals = [h["val/loss"] for h in rows if "val/loss" in h]
        if vals:
            out["best_val_loss"] = min(vals)
        summary[part or "training"] = out
    return summary


def main() -> int:
    return run_stage("train_baseline", run, Path("metrics/train_baseline/{item}.json"), METHODS)


if __name__ == "__main__":
    exit_process(main())
