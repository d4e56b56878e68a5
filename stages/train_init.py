"""DVC stage `train_init`: the Joint Initialization Network -> models/init.pt.

Trains on the train windows of data/frames + data/cube (params ``train_init``), validates on
val every epoch, logs to dvclive/train_init (loss curves for `dvc plots show`, the last
epoch's losses for `dvc exp show`), checkpoints every epoch under models/checkpoints/ (a
killed run resumes there), and writes metrics/train_init.json (epochs, the last epoch's losses).
The model file records what it was trained on (:func:`model.model_inputs.init_inputs`: the
caches' frame rate and cube settings, train_init.cube_points, the sha256 of hand.model_path).
With ``train_init.shape_input`` the network also reads each segment's subject shape (the beta of
its hand template in hand.model_path's shape space).
Under ``torchrun`` every rank trains (data-parallel, :mod:`model.distributed`) and rank 0 alone
writes the checkpoints, the logs, the model and the metrics.
"""

from __future__ import annotations

from pathlib import Path

from model.distributed import main_process
from model.model_inputs import file_sha256, init_inputs
from model.model_io import save_model
from model.training import InitTrainParams, train_init_net
from pipeline.errors import exit_process
from pipeline.hand.layer import load_hand_model
from pipeline.params import dataclass_params, hand_model_path, section
from stages.stage import run_stage

FRAMES_DIR = Path("data/frames")
CUBE_DIR = Path("data/cube")
MODEL = Path("models/init.pt")
RUN_DIR = Path("models/checkpoints/train_init")
LIVE_DIR = Path("dvclive/train_init")
METRICS = Path("metrics/train_init.json")


def run(params: dict, timings: dict) -> dict:
    cfg = dataclass_params(InitTrainParams, section(params, "train_init"), "train_init")
    hand_path = hand_model_path(params)
    hand_sha256 = file_sha256(hand_path)
    hand = load_hand_model(hand_path) if cfg.shape_input else None   # its shape space gives the segments' betas
    result = train_init_net(FRAMES_DIR, CUBE_DIR, cfg, RUN_DIR, live_dir=LIVE_DIR, hand=hand)
    if not main_process():
        return {}
    save_model(result.model, MODEL, init_inputs(FRAMES_DIR, CUBE_DIR, cfg.cube_points, hand_sha256,
                                                result.model.length_scale))
    last = result.history[-1]
    summary = {"epochs": len(result.history), "train_loss": last["train/loss"], "val_loss": last.get("val/loss")}
    return summary


def main() -> int:
    return run_stage("train_init", run, METRICS if main_process() else None)


if __name__ == "__main__":
    exit_process(main())
