"""``gears diagnose``: where the networks' joint error is — by interaction phase and by joint
group — for the ``full`` model and the initializer alone (``init_only``), on one split.

Per frame, the phase comes from the ground-truth joints' closest signed distance ``d`` to
the object (:func:`interaction_phases`): ``holding`` (d < 5 mm, and any gap between
holding frames), ``approach`` (before the first holding frame, d > 2 cm), ``closing``
(before the first holding frame, d <= 2 cm), ``release`` (after the last holding frame).
A segment that never holds is all approach / closing. Joint groups (21-joint indices,
:mod:`pipeline.hand.kinematic_tree`): knuckles (the five finger bases), middle joints (the
two joints above each base), tips (the five fingertips); the wrist is an input and left out.

The joints are the networks' (data/predictions/{split}.parquet, before the MANO fit)
against the ground truth (data/frames); millimetres.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from model.predictions import read_segment, read_variant_table, segment_object_mesh, split_sequences
from model.scoring import ground_truth_hand
from pipeline.geometry.object_field import ObjectField
from pipeline.hand.model_file import HandModelData

PHASES = ("approach", "closing", "holding", "release")
JOINT_GROUPS = {
    "knuckles": (1, 4, 7, 10, 13),
    "middle joints": (2, 3, 5, 6, 8, 9, 11, 12, 14, 15),
    "tips": (16, 17, 18, 19, 20),
}
HOLD_DISTANCE = 0.005
APPROACH_DISTANCE = 0.02


def interaction_phases(distance: np.ndarray, hold: float = HOLD_DISTANCE,
                       approach: float = APPROACH_DISTANCE) -> np.ndarray:
    """Phase per frame from the hand's closest signed distance to the object, distance (T,)
    metres -> (T,) str array of :data:`PHASES` (module docstring)."""
    distance = np.asarray(distance, dtype=np.float64)
    phases = np.where(distance > approach, "approach", "closing").astype(object)
    held = np.flatnonzero(distance < hold)
    if len(held):
        first, last = held[0], held[-1]
        phases[first:last + 1] = "holding"
        phases[last + 1:] = "release"
    return phases.astype(str)


def split_breakdown(hand_data: HandModelData, frames_dir: str | Path, predictions_path: str | Path,
                    split: str) -> pd.DataFrame:
    """One row per (variant, sequence, frame): phase, the ground truth's closest distance
    (m), and the frame's mean joint error (mm) of each joint group (columns named as
    :data:`JOINT_GROUPS`) and over the 20 predicted joints (``all``)."""
    frames_dir = Path(frames_dir)
    preds = read_variant_table(predictions_path, "predictions").set_index(["variant", "sequence"])
    fields: dict[tuple[str, bool], ObjectField] = {}
    rows = []
    for _, seq in split_sequences(frames_dir, split).iterrows():
        seg = read_segment(frames_dir, seq)
        _, gt = ground_truth_hand(hand_data, seq["hand_template"], seg.global_orient, seg.hand_pose, seg.transl)
        key = (str(seq["object"]), bool(seq["mirrored"]))
        if key not in fields:
            fields[key] = ObjectField(segment_object_mesh(frames_dir, *key))
        local = np.einsum("tji,tkj->tki", seg.scene.object_rot, gt[:, 1:] - seg.scene.object_transl[:, None])
        distance = fields[key].signed_distance(local.reshape(-1, 3)).reshape(len(gt), -1).min(1)
        phase = interaction_phases(distance)
        for variant in sorted({v for v, s in preds.index if s == seg.name}):
            pred = np.asarray(preds.loc[(variant, seg.name), "joints"]).reshape(-1, 21, 3)
            err = np.linalg.norm(pred - gt, axis=-1) * 1e3
            frame = pd.DataFrame({"variant": variant, "sequence": seg.name, "frame": np.arange(len(gt)),
                                  "phase": phase, "distance_m": distance, "all": err[:, 1:].mean(1)})
            for group, joints in JOINT_GROUPS.items():
                frame[group] = err[:, list(joints)].mean(1)
            rows.append(frame)
    return pd.concat(rows, ignore_index=True)


def breakdown_table(rows: pd.DataFrame) -> pd.DataFrame:
    """Mean error (mm) per phase (plus ``all frames``) and variant, per joint group, with the
    frame count: rows (phase, variant), columns frames, all, knuckles, middle joints, tips."""
    cols = ["all", *JOINT_GROUPS]
    out = []
    for phase in (*PHASES, "all frames"):
        sel = rows if phase == "all frames" else rows[rows["phase"] == phase]
        for variant, g in sel.groupby("variant", sort=True):
            out.append({"phase": phase, "variant": variant, "frames": len(g), **g[cols].mean().round(2).to_dict()})
    return pd.DataFrame(out).set_index(["phase", "variant"])
