"""How people grasp against how the synthesizer grasps: statistics of the ground-truth hands of two
frames caches (the real takes' and the synthetic training data's), and a distance per statistic.

Per segment (:func:`segment_grasp`; the truth's vertices against the object's exact signed
distance, every ``stride``-th frame): a frame is a *contact* frame when some hand vertex is within
``CONTACT_M`` of the surface or inside; a finger *touches* when its pad (the vertices its distal
joint moves most) does. The statistics (:func:`grasp_statistics`), over the contact frames unless
said otherwise:

- ``touch_<finger>_pct``: how often each finger touches; ``fingers_touching``: how many do;
- ``object_in_wrist_mm``: where the object's centre sits in the wrist's frame (x, y, z);
- ``contact_joints_mm``: the mean wrist-frame joints (21 x 3) -- the grasp's shape;
- ``flexion_<finger>_rad``: the summed rotation angles of each finger's three joints;
- ``aperture_ratio``: thumb-tip-to-index-tip distance at the first contact frame over the object's
  middle extent (its bounding box's second-longest side);
- ``tip_distance_mm`` / ``joint_distance_mm``: per phase (``approach``: frames before the first
  contact; ``contact``), the median signed distance of the five tips / of all 21 joints to the
  surface.

:func:`compare` puts two sets side by side with a distance per statistic: the 1-D Wasserstein
distance between the per-frame (or per-segment) values for scalars, the Euclidean distance of the
means for vectors (mm for positions, averaged over joints for ``contact_joints_mm``).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import torch
from scipy.stats import wasserstein_distance

from model.contact_repair import finger_pads
from model.predictions import read_segment, segment_object_mesh
from model.scoring import ground_truth_hand
from pipeline.data.feature_cache import read_sequences
from pipeline.geometry.object_field import ObjectField
from pipeline.geometry.object_frame import to_object_frame
from pipeline.hand.kinematic_tree import FINGER_CHAINS, TIP_ORDER
from pipeline.hand.layer import HandModel
from pipeline.hand.model_file import HandModelData

CONTACT_M = 0.002
FINGER_POSE_JOINTS = {"index": (1, 2, 3), "middle": (4, 5, 6), "pinky": (7, 8, 9), "ring": (10, 11, 12),
                      "thumb": (13, 14, 15)}


def segment_grasp(hand_data: HandModelData, pads: list[np.ndarray], frames_dir: Path, seq: pd.Series,
                  field: ObjectField, extents: np.ndarray, stride: int = 1) -> dict:
    """One segment's per-frame grasp measurements (module docstring), every ``stride``-th frame:
    contact (F,) bool, touch (F,5) bool, object_in_wrist (F,3) m, joints_local (F,21,3) m,
    flexion (F,5) rad, tip_d (F,5) and joint_d (F,21) m signed distances, first_contact (int or
    -1, in the kept frames), aperture_ratio (float or nan)."""
    seg = read_segment(frames_dir, seq)
    keep = np.arange(0, len(seg.traj), stride)
    verts, joints = ground_truth_hand(hand_data, seq["hand_template"], seg.global_orient[keep],
                                      seg.hand_pose[keep], seg.transl[keep])
    rot, trans = seg.scene.object_rot[keep], seg.scene.object_transl[keep]
    local_v = to_object_frame(verts, rot, trans)
    local_j = to_object_frame(joints, rot, trans)
    d_v = field.signed_distance(local_v.reshape(-1, 3)).reshape(local_v.shape[:2])
    d_j = field.signed_distance(local_j.reshape(-1, 3)).reshape(local_j.shape[:2])
    contact = d_v.min(1) <= CONTACT_M
    touch = np.stack([d_v[:, p].min(1) <= CONTACT_M for p in pads], 1)
    wrist_rot, wrist_pos = seg.scene.wrist_rot[keep], seg.scene.wrist_pos[keep]
    object_in_wrist = np.einsum("tji,tj->ti", wrist_rot, trans - wrist_pos)
    pose = seg.hand_pose[keep].reshape(len(keep), 15, 3)
    angles = np.linalg.norm(pose, axis=-1)                                          # (F,15) joints 1..15
    flexion = np.stack([angles[:, [j - 1 for j in FINGER_POSE_JOINTS[f]]].sum(1) for f in TIP_ORDER], 1)
    first = int(np.argmax(contact)) if contact.any() else -1
    ratio = np.nan
    if first >= 0:
        aperture = np.linalg.norm(joints[first, 16] - joints[first, 17])
        ratio = float(aperture / np.sort(extents)[1])
    tips = [FINGER_CHAINS[f][-1] for f in TIP_ORDER]
    return {"contact": contact, "touch": touch, "object_in_wrist": object_in_wrist,
            "joints_local": seg.joints_local[keep], "flexion": flexion, "tip_d": d_j[:, tips], "joint_d": d_j,
            "first_contact": first, "aperture_ratio": ratio}


def collect(hand_data: HandModelData, frames_dir: str | Path, seqs: pd.DataFrame, stride: int = 1) -> list[dict]:
    """:func:`segment_grasp` of every row of ``seqs`` (a frames cache's sequences table)."""
    frames_dir = Path(frames_dir)
    pads = finger_pads(HandModel(hand_data, dtype=torch.float64))
    fields: dict[tuple[str, bool], tuple[ObjectField, np.ndarray]] = {}
    out = []
    for _, seq in seqs.iterrows():
        key = (str(seq["object"]), bool(seq["mirrored"]))
        if key not in fields:
            mesh = segment_object_mesh(frames_dir, *key)
            fields[key] = (ObjectField(mesh), np.asarray(mesh.extents))
        out.append(segment_grasp(hand_data, pads, frames_dir, seq, *fields[key], stride=stride))
    return out


def grasp_statistics(segments: list[dict]) -> dict[str, np.ndarray]:
    """The per-frame (per-segment for ``aperture_ratio``) samples of every statistic of the
    module docstring, pooled over ``segments``; vectors as (N, D) arrays."""
    cat = {k: np.concatenate([s[k] for s in segments]) for k in ("contact", "touch", "object_in_wrist",
                                                                  "joints_local", "flexion", "tip_d", "joint_d")}
    c = cat["contact"]
    approach = np.concatenate([np.arange(len(s["contact"])) < (s["first_contact"] if s["first_contact"] >= 0
                                                               else len(s["contact"])) for s in segments])
    out: dict[str, np.ndarray] = {}
    for k, finger in enumerate(TIP_ORDER):
        out[f"touch_{finger}_pct"] = cat["touch"][c, k].astype(float) * 100.0
    out["fingers_touching"] = cat["touch"][c].sum(1).astype(float)
    out["object_in_wrist_mm"] = cat["object_in_wrist"][c] * 1000.0
    out["contact_joints_mm"] = cat["joints_local"][c].reshape(-1, 63) * 1000.0
    for k, finger in enumerate(TIP_ORDER):
        out[f"flexion_{finger}_rad"] = cat["flexion"][c, k]
    out["aperture_ratio"] = np.array([s["aperture_ratio"] for s in segments if np.isfinite(s["aperture_ratio"])])
    for phase, mask in (("approach", approach), ("contact", c)):
        out[f"tip_distance_{phase}_mm"] = np.median(cat["tip_d"][mask], 1) * 1000.0 if mask.any() else np.zeros(0)
        out[f"joint_distance_{phase}_mm"] = np.median(cat["joint_d"][mask], 1) * 1000.0 if mask.any() else np.zeros(0)
    out["contact_frame_pct"] = c.astype(float) * 100.0
    return out


def compare(a: dict[str, np.ndarray], b: dict[str, np.ndarray]) -> pd.DataFrame:
    """One row per statistic: the mean of ``a`` and of ``b`` (vectors: their mean vectors' norm
    is not shown, the first three components are) and the distance (module docstring)."""
    rows = []
    for key in a:
        x, y = a[key], b[key]
        if len(x) == 0 or len(y) == 0:
            rows.append({"statistic": key, "a": None, "b": None, "distance": None, "kind": "empty"})
            continue
        if x.ndim == 1:
            rows.append({"statistic": key, "a": float(x.mean()), "b": float(y.mean()),
                         "distance": float(wasserstein_distance(x, y)), "kind": "wasserstein"})
        else:
            mx, my = x.mean(0), y.mean(0)
            dist = np.linalg.norm((mx - my).reshape(-1, 3), axis=1).mean()
            rows.append({"statistic": key, "a": [round(float(v), 2) for v in mx[:3]],
                         "b": [round(float(v), 2) for v in my[:3]], "distance": float(dist), "kind": "mean distance"})
    return pd.DataFrame(rows)


def sample_segments(frames_dir: str | Path, split: str | None = None, origin: str | None = None, limit: int | None = None,
                    seed: int = 0) -> pd.DataFrame:
    """Rows of a frames cache's sequences table: of ``split`` and ``origin`` (None: any), at
    most ``limit`` drawn without replacement (seeded), in name order."""
    seqs = read_sequences(Path(frames_dir))
    if split is not None:
        seqs = seqs[seqs["split"] == split]
    if origin is not None:
        seqs = seqs[seqs["origin"] == origin]
    if limit is not None and len(seqs) > limit:
        seqs = seqs.iloc[np.sort(np.random.default_rng(seed).choice(len(seqs), limit, replace=False))]
    return seqs.sort_values("sequence").reset_index(drop=True)


def comparison_plot(table: pd.DataFrame, out: str | Path, labels: tuple[str, str], title: str) -> None:
    """A PNG: for every scalar statistic of :func:`compare`'s ``table``, the two sets' means
    side by side (``labels``), the distance in the panel's title."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = table[table["kind"] == "wasserstein"].reset_index(drop=True)
    cols = 5
    fig, axes = plt.subplots(int(np.ceil(len(rows) / cols)), cols, figsize=(3.0 * cols, 2.4 * np.ceil(len(rows) / cols)))
    for ax, (_, r) in zip(np.ravel(axes), rows.iterrows()):
        ax.bar([0, 1], [r["a"], r["b"]], color=["tab:grey", "tab:orange"])
        ax.set_xticks([0, 1], labels, fontsize=7)
        ax.set_title(f"{r['statistic']}\nW1 = {r['distance']:.2f}", fontsize=8)
        ax.tick_params(labelsize=7)
    for ax in np.ravel(axes)[len(rows):]:
        ax.axis("off")
    fig.suptitle(title, fontsize=9)
    fig.tight_layout()
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_name(out.name + ".tmp.png")
    fig.savefig(tmp, dpi=100)
    plt.close(fig)
    tmp.replace(out)
