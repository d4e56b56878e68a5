"""``gears diagnose``: where the networks' joint error is — by interaction phase and by joint
group — for the ``full`` model and the initializer alone (``init_only``), on one split.

Per frame, the phase comes from the ground-truth joints' closest signed distance ``d`` to
the object (:func:`interaction_phases`): ``holding`` (d < 5 mm, and any gap between
holding frames), ``approach`` (before the first holding frame, d > 2 cm), ``closing``
(before the first holding frame, d <= 2 cm), ``release`` (after the last holding frame).
A segment that never holds is all approach / closing. Joint groups (21-joint indices,
:mod:`pipeline.hand.kinematic_tree`): knuckles (the five finger bases), middle joints (the
two joints above each base), tips (the five fingertips); the wrist is an input and left out.

The error of the tips in contact (true tip within 5 mm of the surface) is also split along
the object (:func:`normal_tangential`): the part along the surface normal at the true tip
(a gap or a penetration, what a sensor of the nearby surface sees) and the part across it
(where on the surface the tip is, which the local shape alone does not tell).
:func:`distance_table` sorts every predicted joint by its true distance to the surface
(:data:`DISTANCE_BANDS`): how much of the error lies where the sensor sees the surface.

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
TIP_COMPONENTS = ("contact tips", "normal", "tangential")
# the true joint's unsigned distance to the surface (m): in contact, elsewhere within the
# sphere sensor's default radius (2.5 cm), beyond it
DISTANCE_BANDS = (("contact < 5 mm", 0.0, 0.005), ("5 mm - 2.5 cm", 0.005, 0.025), ("> 2.5 cm", 0.025, np.inf))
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


def surface_normals(field: ObjectField, points: np.ndarray, step: float = 1e-3) -> np.ndarray:
    """Unit gradients of the signed distance at points (Q,3) -> (Q,3), by central differences
    of ``step`` metres (outward normals on and near the surface)."""
    points = np.asarray(points, np.float64)
    grad = np.stack([field.signed_distance(points + step * e) - field.signed_distance(points - step * e)
                     for e in np.eye(3)], -1)
    return grad / np.maximum(np.linalg.norm(grad, axis=-1, keepdims=True), 1e-12)


def normal_tangential(error: np.ndarray, normal: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Error vectors (...,3) split along unit normals (...,3): (|e.n|, |e - (e.n) n|), (...) each,
    in the error's unit."""
    along = np.einsum("...i,...i->...", error, normal)
    across = np.linalg.norm(error - along[..., None] * normal, axis=-1)
    return np.abs(along), across


def split_breakdown(hand_data: HandModelData, frames_dir: str | Path, predictions_path: str | Path,
                    split: str) -> pd.DataFrame:
    """One row per (variant, sequence, frame): phase, the ground truth's closest distance
    (m), and the frame's mean joint error (mm) of each joint group (columns named as
    :data:`JOINT_GROUPS`) and over the 20 predicted joints (``all``); of the tips in contact
    (NaN in a frame without one): their mean error, and its parts along and across the
    surface normal at the true tip (:data:`TIP_COMPONENTS`, mm)."""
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
        rot = seg.scene.object_rot
        local = np.einsum("tji,tkj->tki", rot, gt[:, 1:] - seg.scene.object_transl[:, None])
        joint_distance = fields[key].signed_distance(local.reshape(-1, 3)).reshape(len(gt), -1)
        distance = joint_distance.min(1)
        phase = interaction_phases(distance)
        tips = list(JOINT_GROUPS["tips"])
        tip_rows = [t - 1 for t in tips]
        contact = np.abs(joint_distance[:, tip_rows]) < HOLD_DISTANCE                      # (T,5)
        normals = surface_normals(fields[key], local[:, tip_rows].reshape(-1, 3)).reshape(len(gt), -1, 3)
        bands = [(band, (np.abs(joint_distance) >= lo) & (np.abs(joint_distance) < hi))   # (T,20) each
                 for band, lo, hi in DISTANCE_BANDS]
        for variant in sorted({v for v, s in preds.index if s == seg.name}):
            pred = np.asarray(preds.loc[(variant, seg.name), "joints"]).reshape(-1, 21, 3)
            err = np.linalg.norm(pred - gt, axis=-1) * 1e3
            frame = pd.DataFrame({"variant": variant, "sequence": seg.name, "frame": np.arange(len(gt)),
                                  "phase": phase, "distance_m": distance, "all": err[:, 1:].mean(1)})
            for group, joints in JOINT_GROUPS.items():
                frame[group] = err[:, list(joints)].mean(1)
            tip_error = np.einsum("tji,tkj->tki", rot, pred[:, tips] - gt[:, tips])  # object frame
            parts = (np.linalg.norm(tip_error, axis=-1), *normal_tangential(tip_error, normals))
            frame["contact tip count"] = contact.sum(1)
            for band, inside in bands:
                frame[f"{band} joints"] = inside.sum(1)
                frame[f"{band} error sum"] = (err[:, 1:] * inside).sum(1)
            with np.errstate(invalid="ignore"):
                for name, part in zip(TIP_COMPONENTS, parts):
                    frame[name] = (part * contact).sum(1) / contact.sum(1) * 1e3
            rows.append(frame)
    return pd.concat(rows, ignore_index=True)


def breakdown_table(rows: pd.DataFrame) -> pd.DataFrame:
    """Mean error (mm) per phase (plus ``all frames``) and variant, per joint group, with the
    frame count: rows (phase, variant), columns frames, all, knuckles, middle joints, tips (and
    contact tips, normal, tangential when the rows have them; over the frames with a tip in
    contact)."""
    cols = ["all", *JOINT_GROUPS, *(c for c in TIP_COMPONENTS if c in rows)]
    out = []
    for phase in (*PHASES, "all frames"):
        sel = rows if phase == "all frames" else rows[rows["phase"] == phase]
        for variant, g in sel.groupby("variant", sort=True):
            out.append({"phase": phase, "variant": variant, "frames": len(g), **g[cols].mean().round(2).to_dict()})
    return pd.DataFrame(out).set_index(["phase", "variant"])


def distance_table(rows: pd.DataFrame) -> pd.DataFrame:
    """Per variant and :data:`DISTANCE_BANDS` band (the true joint's distance to the surface):
    joint-frames, their mean error (mm) and their share of the variant's summed error, from
    :func:`split_breakdown`'s rows."""
    out = []
    for variant, g in rows.groupby("variant", sort=True):
        total = sum(g[f"{band} error sum"].sum() for band, _, _ in DISTANCE_BANDS)
        for band, _, _ in DISTANCE_BANDS:
            n, err = g[f"{band} joints"].sum(), g[f"{band} error sum"].sum()
            out.append({"band": band, "variant": variant, "joint-frames": int(n),
                        "mean error": round(err / max(n, 1), 2), "share of error": round(err / total, 3)})
    return pd.DataFrame(out).set_index(["band", "variant"])
