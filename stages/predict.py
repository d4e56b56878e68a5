"""DVC stage `predict`: the networks' joints on the held-out splits -> data/predictions/.

For every segment of ``predict.splits`` (test and val): the Joint Initialization Network on
the cached cube crops (data/cube, the first ``train_init.cube_points`` that models/init.pt
records, as in training) and trajectory features (data/frames), then the sphere sensor at
the initialized joints and the Joint Displacement Network
(:meth:`model.predictor.GearsPredictor.network_joints`). The sensor settings are the model
files' own: params.yaml's frames.fps, sensor.cube, sensor.sphere, train_init.cube_points and
hand.model_path must agree with them (:func:`model.trained_predictor.load_predictor`), and
the caches with the initializer. Writes ``data/predictions/{split}.parquet`` (variants
``full`` and ``init_only``, world joints) and metrics/predict.json (the network joints'
MPJPE over the 21 joints and over the 20 predicted ones, before any MANO fit). With
``evaluate.given_shape`` an initializer that reads the shape is given each segment's true one.
"""

from __future__ import annotations

import time
from pathlib import Path

import torch

from model.inference_params import benchmark_given_shape
from model.predictions import predict_split
from model.trained_predictor import load_predictor
from pipeline.atomic import atomic_dir
from pipeline.errors import exit_process
from pipeline.params import hand_model_path
from stages.stage import run_stage

FRAMES_DIR = Path("data/frames")
CUBE_DIR = Path("data/cube")
INIT_MODEL = Path("models/init.pt")
DISP_MODEL = Path("models/disp.pt")
OUT_DIR = Path("data/predictions")
METRICS = Path("metrics/predict.json")


def run(params: dict, timings: dict) -> dict:
    predictor = load_predictor(INIT_MODEL, DISP_MODEL, hand_model_path(params), params)
    cfg = predictor.params
    torch.set_num_threads(cfg.predict.threads)
    given_shape = benchmark_given_shape(params)
    summary: dict = {}
    with atomic_dir(OUT_DIR) as tmp:
        for split in cfg.predict.splits:
            t0 = time.perf_counter()
            stats = predict_split(predictor, FRAMES_DIR, CUBE_DIR, split, tmp / f"{split}.parquet", str(INIT_MODEL),
                                  given_shape=given_shape)
            w = stats["frames"] / stats["frames"].sum()
            summary[split] = {"segments": int(len(stats)), "frames": int(stats["frames"].sum()),
                              **{f"network_{m}": {v: round(float((stats[f"{v}_{m}"] * w).sum()), 3)
                                                  for v in ("full", "init_only")}
                                 for m in ("mpjpe_mm", "mpjpe20_mm")}}
            timings[split] = round(time.perf_counter() - t0, 1)
    return summary


def main() -> int:
    return run_stage("predict", run, METRICS)


if __name__ == "__main__":
    exit_process(main())
