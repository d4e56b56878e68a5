"""DVC stage `train_disp`: the Joint Displacement Network -> models/disp.pt.

Trains on the train windows of data/sphere (the initialized joints and their sphere
features; params ``train_disp``), validates on val, logs to dvclive/train_disp, checkpoints
under models/checkpoints/ and writes metrics/train_disp.json (epochs, losses, and the val windows'
MPJPE of the initialized and of the refined joints). ``train_disp.enabled: false`` (the
"w/o displacement" ablation) writes a network with a zero output layer and trains nothing.
Under ``torchrun`` every rank trains (data-parallel, :mod:`model.distributed`) and rank 0 alone
writes the checkpoints, the logs, the model and the metrics.
"""

from __future__ import annotations

from pathlib import Path

import torch

from model.dataset import WindowDataset
from model.disp_net import template_joints
from model.distributed import main_process
from model.model_inputs import disp_inputs, file_sha256
from model.model_io import save_model
from model.training import DispTrainParams, build_disp_net, sphere_radius, train_disp_net, window_mpjpe
from pipeline.errors import exit_process
from pipeline.hand.layer import load_hand_model
from pipeline.params import dataclass_params, hand_model_path, section
from stages.stage import run_stage

FRAMES_DIR = Path("data/frames")
CUBE_DIR = Path("data/cube")
SPHERE_DIR = Path("data/sphere")
MODEL = Path("models/disp.pt")
RUN_DIR = Path("models/checkpoints/train_disp")
LIVE_DIR = Path("dvclive/train_disp")
METRICS = Path("metrics/train_disp.json")


def run(params: dict, timings: dict) -> dict:
    cfg = dataclass_params(DispTrainParams, section(params, "train_disp"), "train_disp")
    hand_path = hand_model_path(params)
    template = template_joints(load_hand_model(hand_path))
    summary: dict = {"enabled": cfg.enabled, "use_attention": cfg.use_attention}
    if cfg.enabled:
        result = train_disp_net(FRAMES_DIR, CUBE_DIR, SPHERE_DIR, template, cfg, RUN_DIR, live_dir=LIVE_DIR)
        model = result.model
        last = result.history[-1]
        summary.update(epochs=len(result.history), train_loss=last["train/loss"], val_loss=last.get("val/loss"))
    else:
        model = build_disp_net(template, cfg, use_sensor=sphere_radius(FRAMES_DIR, SPHERE_DIR) > 0)
    if not main_process():
        return summary
    save_model(model, MODEL, disp_inputs(FRAMES_DIR, CUBE_DIR, SPHERE_DIR, file_sha256(hand_path), model.length_scale))
    torch.set_num_threads(cfg.threads)
    val = WindowDataset(FRAMES_DIR, CUBE_DIR, ("val",), cfg.window, cfg.stride, include_synthetic=False,
                        sphere_dir=SPHERE_DIR, with_cube=False)
    if len(val):
        summary["val"] = {k: round(v, 3) for k, v in window_mpjpe(model, val).items()}
    if not cfg.enabled:  # DVCLive's outputs still exist: one step with the val errors
        from dvclive import Live

        with Live(str(LIVE_DIR), dvcyaml=False, save_dvc_exp=False) as live:
            for name, value in summary.get("val", {}).items():
                live.log_metric(f"val/{name}", value)
            live.next_step()
    return summary


def main() -> int:
    return run_stage("train_disp", run, METRICS if main_process() else None)


if __name__ == "__main__":
    exit_process(main())
