"""Writing the open hand: the model file, its render and its measurements."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import open3d as o3d
import torch

from pipeline.hand.layer import HandModel
from pipeline.hand.measure import hand_length, palm_width
from pipeline.hand.model_file import HandModelData
from pipeline.hand.pose_space import hand_axes, named_pose
from pipeline.hand.render import render_meshes

RENDER_POSES = ("flat", "fist", "pinch", "spread")


def posed_meshes(data: HandModelData, poses=RENDER_POSES) -> list[tuple[str, np.ndarray, np.ndarray]]:
    """(pose name, vertices (V,3), faces) for each named pose of the model."""
    model = HandModel(data, dtype=torch.float64)
    zeros = torch.zeros(1, 3, dtype=torch.float64)
    rest = model(zeros, torch.zeros(1, 45, dtype=torch.float64)).joints[0].numpy()
    axes = hand_axes(rest)
    out = []
    for name in poses:
        pose = torch.as_tensor(named_pose(axes, name))[None]
        out.append((name, model(zeros, pose).vertices[0].numpy(), data.faces))
    return out


def render_hand(data: HandModelData, out: str | Path) -> Path:
    """PNG of the hand at rest and in a few poses (two views each)."""
    return render_meshes(posed_meshes(data), out)


def hand_summary(data: HandModelData) -> dict:
    """Measurements and mesh checks of a model at rest (the stage's metrics)."""
    model = HandModel(data, dtype=torch.float64)
    joints = model(torch.zeros(1, 3, dtype=torch.float64),
                   torch.zeros(1, 45, dtype=torch.float64)).joints[0].numpy()
    mesh = o3d.geometry.TriangleMesh(o3d.utility.Vector3dVector(data.v_template),
                                     o3d.utility.Vector3iVector(data.faces.astype(np.int32)))
    return {
        "vertices": int(data.num_vertices), "faces": int(len(data.faces)),
        "hand_length_m": round(hand_length(joints), 5),
        "palm_width_m": round(palm_width(data.v_template, data.weights, joints), 5),
        "watertight": bool(mesh.is_watertight()),
        "self_intersecting": bool(mesh.is_self_intersecting()),
        "volume_cm3": round(float(mesh.get_volume()) * 1e6, 2),
        "j_regressor_error_m": float(np.abs(data.j_regressor @ data.v_template - data.joints).max()),
    }
