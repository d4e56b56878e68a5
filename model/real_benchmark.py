"""The real-motion benchmark: every Table 1 method on the real captures (``data/real_mocap``) of
the held-out objects, scored as the evaluate stage scores the synthetic ones.

The takes go through the dataset's own frames and cube code (:func:`model.size_benchmark.build_caches`
with the ``frames`` and ``sensor.cube`` params), then every method predicts joints and the
same MANO fit makes its hand (:func:`model.size_benchmark.predict_methods` / ``fit_methods``):
GEARS (``full``) and its initializer alone (``init_only``), the Table 1 baselines, and three
references placed rather than predicted:

- ``baseline``: the mean training pose of the dataset (``data/frames``' train split) at the
  given wrist, as the evaluate stage's;
- ``real_mean``: the mean wrist-frame joints of the real takes of train objects, placed at the
  given wrist and fitted like a method -- what knowing only how people hold train objects gives;
- ``truth``: the repaired ground truth itself (its own parameters, the take's shape recovered
  from its template), so its row reads the truth's own PD / IV (MPJPE 0: a check that the
  scoring sees what the conversion wrote).

Where the error sits (:func:`joint_phase_errors`): per joint (21, MANO order) and per phase
-- frames where the truth touches the object (its contact map is not empty) against the rest.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import torch

from model.fit_mano import template_betas
from model.predictions import (read_segment, read_variant_table, split_sequences, variant_rows)
from model.scoring import METRIC_KEYS, pooled_bootstrap, segment_sums
from pipeline.data.feature_cache import CacheError, column_array, read_row_group, read_sequences, write_row_groups
from pipeline.geometry.object_frame import wrist_to_world
from pipeline.hand.layer import HandModel

def mean_local_joints(frames_dir: str | Path, split: str = "train") -> np.ndarray:
    """The mean wrist-frame joints (21,3) m over every frame of ``split`` in a frames cache."""
    frames_dir = Path(frames_dir)
    seqs = read_sequences(frames_dir)
    rows = seqs[seqs["split"] == split]
    if rows.empty:
        raise CacheError(f"{frames_dir}: no {split} segments for the mean joints")
    total, count = np.zeros(63), 0
    for _, seq in rows.iterrows():
        local = column_array(read_row_group(frames_dir / seq["file"], int(seq["row_group"]), ["joints_local"]),
                             "joints_local", np.float64)
        total += local.sum(0)
        count += len(local)
    return (total / count).reshape(21, 3)


def placed_predictions(frames_dir: str | Path, split: str, variant: str, local_joints: np.ndarray,
                       out_path: str | Path, hand_sha256: str) -> Path:
    """A predictions file whose ``variant`` puts the same wrist-frame joints ``local_joints``
    (21,3) at every frame's given wrist, for every segment of ``split``."""
    frames_dir = Path(frames_dir)
    tables = []
    for _, seq in split_sequences(frames_dir, split).iterrows():
        seg = read_segment(frames_dir, seq)
        local = np.broadcast_to(local_joints, (len(seg.traj), 21, 3))
        tables.append(variant_rows(variant, seg.name, {"joints": wrist_to_world(local, seg.scene.wrist_pos,
                                                                                seg.scene.wrist_rot)}))
    write_row_groups(Path(out_path), tables, "predictions", {"hand_sha256": hand_sha256})
    return Path(out_path)


def truth_fits(hand: HandModel, frames_dir: str | Path, split: str, out_path: str | Path) -> Path:
    """A fits file of variant ``truth``: every segment's own ground-truth parameters (the
    shape from its template, :func:`template_betas`) and joints."""
    frames_dir = Path(frames_dir)
    tables = []
    dtype = hand.v_template.dtype
    for _, seq in split_sequences(frames_dir, split).iterrows():
        seg = read_segment(frames_dir, seq)
        n = len(seg.traj)
        betas = np.tile(template_betas(hand, seq["hand_template"]), (n, 1))
        with torch.no_grad():
            joints = hand(*(torch.as_tensor(x, dtype=dtype) for x in (seg.global_orient, seg.hand_pose, betas,
                                                                        seg.transl))).joints.double().numpy()
        tables.append(variant_rows("truth", seg.name, {"global_orient": seg.global_orient, "hand_pose": seg.hand_pose,
                                                       "transl": seg.transl, "betas": betas, "joints": joints}))
    write_row_groups(Path(out_path), tables, "fits")
    return Path(out_path)


def joint_phase_errors(frames_dir: str | Path, fits_paths: list[Path], scores: pd.DataFrame, split: str) -> dict:
    """Per variant of ``fits_paths``: ``per_joint_mm`` (21 values, MANO order, mean over the
    split's frames) and ``phase_mm`` {``contact``: MPJPE over the frames where the truth
    touches the object, ``free``: over the others, ``contact_frames``, ``free_frames``}.
    ``scores``: the split's rows of :func:`model.scoring.score_split` (their C-IoU is defined
    exactly on the truth's contact frames)."""
    frames_dir = Path(frames_dir)
    fits = pd.concat([read_variant_table(p, "fits") for p in fits_paths]).set_index(["variant", "sequence"])
    truth = {}
    for _, seq in split_sequences(frames_dir, split).iterrows():
        seg = read_segment(frames_dir, seq)
        truth[seg.name] = wrist_to_world(seg.joints_local, seg.scene.wrist_pos, seg.scene.wrist_rot)
    contact = {(r["variant"], r["sequence"]): np.isfinite(np.asarray(r["ciou_pct_per_frame"], np.float64))
               for _, r in scores.iterrows()}
    out = {}
    for variant in dict.fromkeys(v for v, _ in fits.index):
        errors, touching = [], []
        for name, gt in truth.items():
            pred = fits.loc[(variant, name), "joints"].reshape(-1, 21, 3)
            errors.append(np.linalg.norm(pred - gt, axis=-1) * 1000.0)   # (T,21) mm
            touching.append(contact[(variant, name)])
        err, touch = np.concatenate(errors), np.concatenate(touching)
        frame_err = err.mean(1)
        out[variant] = {"per_joint_mm": [round(float(v), 3) for v in err.mean(0)],
                        "phase_mm": {"contact": round(float(frame_err[touch].mean()), 3) if touch.any() else None,
                                     "free": round(float(frame_err[~touch].mean()), 3) if (~touch).any() else None,
                                     "contact_frames": int(touch.sum()), "free_frames": int((~touch).sum())}}
    return out


def ratio_bootstrap(scores: pd.DataFrame, variant: str, reference: str, metric: str = "mpjpe_mm",
                    rounds: int = 2000, seed: int = 0) -> dict:
    """Pooled ``metric`` of ``variant`` over that of ``reference`` on the same segments, with a
    95 % interval from a paired bootstrap over segments: {"ratio", "ci95": [lo, hi]}."""
    a, b = segment_sums(scores, variant), segment_sums(scores, reference)
    names = sorted(set(a) & set(b))
    if not names or metric not in METRIC_KEYS:
        return {"ratio": None, "ci95": [None, None]}
    sums = np.array([[side[n][metric][0] for n in names] for side in (a, b)])
    counts = np.array([[side[n][metric][1] for n in names] for side in (a, b)], np.float64)
    ratio, lo, hi = pooled_bootstrap(sums, counts, ratio=True, rounds=rounds, seed=seed)
    return {"ratio": round(ratio, 4), "ci95": [round(lo, 4), round(hi, 4)]}
