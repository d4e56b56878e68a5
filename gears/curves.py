"""``gears curve``: one point of a learning curve of the displacement network (issue 16).

The network is trained on the cached train windows exactly as the ``train_disp`` stage trains
it (:func:`model.training.train_disp_net`: the same datasets, network, loss, seed and
schedule), with some ``train_disp`` settings changed (``--set epochs=24``, ``--set
profile=paper``, ...) and, optionally, only part of the training data (``--subset``):

- ``half_records``: every other recording of each object (both hands of a take stay
  together, and so do a synthesized sequence's), i.e. half the sequences per object;
- ``half_objects``: every other training object (sorted by name), all of its sequences.

Validation is on the whole val split every epoch, as in the stage. The result (settings,
seconds, per-epoch train / val loss, and the val windows' MPJPE of the initialized and of the
refined joints, mm, :func:`model.training.window_mpjpe`) goes to ``OUT/NAME.json``, and
``OUT/curves.png`` is redrawn from every result in OUT. Nothing under ``data/`` or
``models/`` is written; checkpoints go to ``OUT/NAME/`` (a killed run resumes there).
"""

from __future__ import annotations

import json
import time
from functools import partial
from pathlib import Path

import numpy as np
import pandas as pd
import torch

from model.dataset import WindowDataset
from model.disp_net import template_joints
from model.losses import disp_batch_loss
from model.train import train
from model.training import (DispTrainParams, build_disp_net, cache_fingerprint, sphere_radius, train_config,
                            train_disp_net, window_mpjpe)
from pipeline.atomic import atomic_write_text
from pipeline.errors import UserError
from pipeline.hand.layer import load_hand_model
from pipeline.params import dataclass_params, hand_model_path, section

SUBSETS = ("all", "half_records", "half_objects")


def subset_windows(sequences: pd.DataFrame, windows: np.ndarray, subset: str) -> np.ndarray:
    """Indices (ascending) of the windows kept by ``subset`` (see the module docstring).

    sequences: a :class:`model.dataset.WindowDataset`'s segment table (columns ``object``,
    ``record``); windows (W,2) its (segment index, start frame) rows -> (W',) int64."""
    if subset == "all":
        keep = np.ones(len(sequences), bool)
    elif subset == "half_records":
        rank = sequences.groupby("object")["record"].rank(method="dense").astype(int)
        keep = (rank % 2 == 1).to_numpy()
    elif subset == "half_objects":
        keep = sequences["object"].isin(sorted(sequences["object"].unique())[::2]).to_numpy()
    else:
        raise UserError(f"--subset must be one of {', '.join(SUBSETS)}, got {subset!r}")
    return np.flatnonzero(keep[windows[:, 0]]) if len(windows) else np.zeros(0, np.int64)


def parse_settings(pairs: list[str]) -> dict:
    """``key=value`` strings -> train_disp overrides; values read as JSON where they parse
    (numbers, true/false), else kept as strings."""
    out = {}
    for pair in pairs:
        key, sep, value = pair.partition("=")
        if not sep or not key:
            raise UserError(f"--set wants key=value, got {pair!r}")
        try:
            out[key] = json.loads(value)
        except json.JSONDecodeError:
            out[key] = value
    return out


def run_curve(name: str, settings: dict, subset: str, out: str | Path, params: dict, *, frames_dir="data/frames",
              cube_dir="data/cube", sphere_dir="data/sphere", progress: bool = True, overwrite: bool = False) -> dict:
    """Train one curve point and write ``out/name.json`` (returned) and ``out/curves.png``;
    an existing ``out/name.json`` is kept unless ``overwrite``."""
    if (Path(out) / f"{name}.json").exists() and not overwrite:
        raise UserError(f"{Path(out) / f'{name}.json'}: exists (choose another name, or --overwrite)")
    cfg = dataclass_params(DispTrainParams, {**section(params, "train_disp"), **settings}, "train_disp")
    if not cfg.enabled:
        raise UserError("gears curve trains the displacement network: train_disp.enabled must stay true")
    out = Path(out)
    run_dir = out / name
    template = template_joints(load_hand_model(hand_model_path(params)))
    val = WindowDataset(frames_dir, cube_dir, ("val",), cfg.window, cfg.stride, include_synthetic=False,
                        sphere_dir=sphere_dir, with_cube=False, cache_size=cfg.cache_segments)
    start = time.perf_counter()
    if subset == "all":
        result = train_disp_net(frames_dir, cube_dir, sphere_dir, template, cfg, run_dir, progress=progress)
    else:
        if cfg.threads:
            torch.set_num_threads(cfg.threads)
        full = WindowDataset(frames_dir, cube_dir, ("train",), cfg.window, cfg.stride,
                             include_synthetic=cfg.use_synthetic, sphere_dir=sphere_dir, with_cube=False,
                             cache_size=cfg.cache_segments)
        keep = subset_windows(full.sequences, full.windows, subset)
        model = build_disp_net(template, cfg, use_sensor=sphere_radius(frames_dir, sphere_dir) > 0)
        tag = f"{cache_fingerprint(frames_dir, sphere_dir)}|loss={cfg.loss}|surface={cfg.surface_weight}|{subset}"
        result = train(model, torch.utils.data.Subset(full, keep.tolist()),
                       partial(disp_batch_loss, kind=cfg.loss, surface_weight=cfg.surface_weight),
                       train_config(cfg), run_dir, val_dataset=val if len(val) else None, progress=progress,
                       data_tag=tag)
    seconds = time.perf_counter() - start
    record = {"name": name, "settings": settings, "subset": subset, "seconds": round(seconds),
              "best_epoch": result.best_epoch,
              "train_loss": [h["train/loss"] for h in result.history],
              "val_loss": [h.get("val/loss") for h in result.history],
              "val": {k: round(v, 3) for k, v in window_mpjpe(result.model, val).items()}}
    atomic_write_text(out / f"{name}.json", json.dumps(record, indent=1) + "\n")
    plot_curves(out)
    return record


def plot_curves(out: str | Path) -> Path:
    """``out/curves.png``: val loss (and train loss, dashed) per epoch of every ``out/*.json``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out = Path(out)
    fig, ax = plt.subplots(figsize=(8, 5))
    for path in sorted(out.glob("*.json")):
        rec = json.loads(path.read_text())
        epochs = np.arange(1, len(rec["val_loss"]) + 1)
        line, = ax.plot(epochs, 1000 * np.asarray(rec["val_loss"], float),
                        label=f"{rec['name']}: val {rec['val']['refined_mpjpe_mm']:.2f} mm")
        ax.plot(epochs, 1000 * np.asarray(rec["train_loss"], float), "--", color=line.get_color(), alpha=0.5)
    ax.set_xlabel("epoch")
    ax.set_ylabel("loss (mm; solid val, dashed train)")
    ax.set_title("displacement network learning curves (val windows' refined MPJPE in the legend)")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    png = out / "curves.png"
    tmp = png.with_name(png.name + ".tmp.png")
    fig.savefig(tmp, dpi=110, bbox_inches="tight")
    plt.close(fig)
    tmp.replace(png)
    return png
