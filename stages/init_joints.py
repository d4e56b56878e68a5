"""DVC stage `init_joints`: the initializer's joints for every frame -> data/init_joints/.

Runs models/init.pt (refused when its record disagrees with train_init.cube_points or
with the frames / cube caches) over every segment of every split (params ``init_joints``; the train
split's joints made test-like by ``train_mode``, see :mod:`model.init_joints`; ``kfold``
also reads ``train_init`` to train its fold models; a shape-reading initializer is fed each
segment's beta, from its hand template in hand.model_path's shape space) and writes the partitioned Parquet cache
plus metrics/init_joints.json (MPJPE of the stored joints per split, the train split's
plain error, the noise's size). ``error_scale`` below 1 (issue 16's ceiling diagnosis)
stores, for every split, the truth plus that fraction of each stored joint's error.
"""

from __future__ import annotations

import logging
from pathlib import Path

import numpy as np
import torch
from pipeline.errors import exit_process
from tqdm import tqdm

from model.dataset import WindowDataset
from model.device import resolve_device
from model.init_joints import (InitJointsParams, add_noise, calibrate_noise, ground_truth, kfold_groups, mpjpe_mm,
                               predict_segment, scale_error, write_init_joints)
from model.model_inputs import check_cube_cache, check_hand, check_params, sensor_settings
from model.model_io import load_model
from model.training import InitTrainParams, train_init_net, train_objects
from pipeline.data.feature_cache import CacheError, read_sequences
from pipeline.hand.layer import load_hand_model
from pipeline.params import dataclass_params, hand_model_path, section
from stages.stage import run_stage

FRAMES_DIR = Path("data/frames")
CUBE_DIR = Path("data/cube")
MODEL = Path("models/init.pt")
OUT_DIR = Path("data/init_joints")
RUN_DIR = Path("models/checkpoints/init_folds")
METRICS = Path("metrics/init_joints.json")
log = logging.getLogger("stages.init_joints")


def run(params: dict, timings: dict) -> dict:
    train_cfg = dataclass_params(InitTrainParams, section(params, "train_init"), "train_init")
    cfg = dataclass_params(InitJointsParams, section(params, "init_joints"), "init_joints")
    torch.set_num_threads(cfg.threads)
    device = resolve_device(cfg.device, "init_joints")
    saved = load_model(MODEL)    # refuse a model trained on other cube points or other caches than it is fed
    check_params({"train_init": {"cube_points": train_cfg.cube_points}}, "params.yaml", {str(MODEL): saved.inputs})
    check_cube_cache(FRAMES_DIR, CUBE_DIR, sensor_settings((str(MODEL), saved.inputs), None), str(MODEL))
    model = saved.net.to(device)
    hand = None
    if train_cfg.shape_input or saved.net.shape_dim:   # the segments' betas, in the shape space it was trained on
        check_hand(hand_model_path(params), "params.yaml: hand.model_path", {str(MODEL): saved.inputs})
        hand = load_hand_model(hand_model_path(params))
    splits = tuple(sorted(read_sequences(FRAMES_DIR)["split"].unique()))
    ds = WindowDataset(FRAMES_DIR, CUBE_DIR, splits, include_synthetic=True, cube_points=train_cfg.cube_points,
                       hand=hand)
    seqs = ds.sequences
    names = seqs["sequence"].astype(str).tolist()
    pred, gt = {}, {}
    for i in tqdm(range(len(seqs)), desc="init_joints", unit="segment"):
        pred[names[i]] = predict_segment(model, ds, i, cfg.chunk_frames)
        gt[names[i]] = ground_truth(ds, i)
    train_names = [n for n, s in zip(names, seqs["split"]) if s == "train"]
    summary: dict = {"train_mode": cfg.train_mode}
    summary["train_plain_mpjpe_mm"] = round(mpjpe_mm([pred[n] for n in train_names], [gt[n] for n in train_names]), 3)
    stored = dict(pred)
    if cfg.train_mode == "noise":
        val_names = [n for n, s in zip(names, seqs["split"]) if s == "val"]
        if not val_names:
            raise CacheError(f"{FRAMES_DIR}: init_joints.train_mode noise needs val segments to calibrate on")
        noise = calibrate_noise([pred[n] - gt[n] for n in train_names], [pred[n] - gt[n] for n in val_names])
        stored.update(add_noise({n: pred[n] for n in train_names}, noise, cfg.seed))
        summary["noise_sigma_mm"] = round(float(1000 * np.sqrt((noise.sigma[1:] ** 2).sum(-1)).mean()), 3)
        summary["noise_rho"] = round(float(noise.rho[1:].mean()), 4)
    elif cfg.train_mode == "kfold":
        objects = train_objects(FRAMES_DIR)
        for f, group in enumerate(kfold_groups(objects, cfg.folds, cfg.seed)):
            rest = tuple(o for o in objects if o not in group)
            log.info("fold %d/%d: predicting %s", f + 1, cfg.folds, ", ".join(group))
            fold_model = train_init_net(FRAMES_DIR, CUBE_DIR, train_cfg, RUN_DIR / f"fold{f}", objects=rest,
                                        hand=hand).model
            fold_model.to(device)
            torch.set_num_threads(cfg.threads)
            for i in np.flatnonzero((seqs["split"] == "train") & seqs["object"].isin(group)):
                stored[names[i]] = predict_segment(fold_model, ds, int(i), cfg.chunk_frames)
    recorded = {"train_mode": cfg.train_mode, "folds": cfg.folds, "seed": cfg.seed}
    if cfg.error_scale != 1.0:   # the ceiling diagnosis; the default's files stay as they were
        log.info("error_scale %g: storing the truth plus that fraction of every error", cfg.error_scale)
        stored = {n: scale_error(stored[n], gt[n], cfg.error_scale) for n in names}
        recorded["error_scale"] = summary["error_scale"] = cfg.error_scale
    rows = write_init_joints(FRAMES_DIR, OUT_DIR, ds, stored, recorded)
    summary["mpjpe_mm"] = {}
    for split in splits:
        sel = [n for n, s in zip(names, seqs["split"]) if s == split]
        summary["mpjpe_mm"][split] = round(mpjpe_mm([stored[n] for n in sel], [gt[n] for n in sel]), 3)
    summary.update(frames=rows)
    return summary


def main() -> int:
    return run_stage("init_joints", run, METRICS)


if __name__ == "__main__":
    exit_process(main())
