"""Writing a synthetic ObMan meta file from a static grasp (keys: :mod:`.meta_format`)."""

from __future__ import annotations

import os
import pickle
from pathlib import Path

import numpy as np

from pipeline.atomic import atomic_write_bytes
from pipeline.data.obman.camera import camera_intrinsics, look_at_camera
from pipeline.data.obman.meta_format import blender_to_opencv, dataset_root, ours_to_obman_joints
from pipeline.data.records import StaticGrasp
from pipeline.geometry.rotations import axis_angle_to_matrix, matrix_to_axis_angle
from pipeline.hand.rigid import apply_rigid


def _as_grasp_array(grasp: StaticGrasp, key: str, shape: tuple) -> np.ndarray:
    value = np.asarray(getattr(grasp, key), dtype=np.float64)
    if len(shape) != value.ndim or any(s not in (-1, v) for s, v in zip(shape, value.shape)):
        raise ValueError(f"grasp {grasp.object_name!r}: {key} has shape {value.shape}, expected {shape}")
    if not np.isfinite(value).all():
        raise ValueError(f"grasp {grasp.object_name!r}: {key} contains NaN or infinite values")
    return value


def write_obman_meta(path: str | Path, grasp: StaticGrasp, object_scale: float,
                     rng: np.random.Generator, split_name: str, *,
                     hand_components: np.ndarray | None = None) -> Path:
    """Write one synthetic ObMan meta pickle (protocol 2, atomically) from a static grasp.

    path: ``.../{split_name}/meta/{idx:08d}.pkl``. grasp: the hand in the object's frame
    (metres) around the object mesh ``grasp.object_mesh`` scaled by ``object_scale`` (its
    model-frame vertices v sit at ``object_scale * v``; pass 1.0 for a mesh already in
    metres). rng draws the camera (:func:`look_at_camera`). hand_components: the (45,45)
    PCA rows of the grasp side's model (``HandModel.hands_components``; a left model's are
    the mirrored right ones), for ``pca_pose`` (zeros when None). The keys are listed in
    :mod:`pipeline.data.obman.meta_format`. Returns ``path``.
    """
    path = Path(path)
    if path.parent.name != "meta" or path.parent.parent.name != split_name:
        raise ValueError(f"{path}: an ObMan meta file must live at <root>/{split_name}/meta/<idx>.pkl")
    if grasp.side not in ("right", "left"):
        raise ValueError(f"grasp {grasp.object_name!r}: side must be 'right' or 'left', got {grasp.side!r}")
    scale = float(object_scale)
    if not np.isfinite(scale) or scale <= 0:
        raise ValueError(f"object_scale must be a positive number, got {object_scale!r}")
    joints = _as_grasp_array(grasp, "joints", (21, 3))
    vertices = _as_grasp_array(grasp, "vertices", (-1, 3))
    global_orient = _as_grasp_array(grasp, "global_orient", (3,))
    hand_pose = _as_grasp_array(grasp, "hand_pose", (45,))
    betas = _as_grasp_array(grasp, "betas", (10,))
    transl = _as_grasp_array(grasp, "transl", (3,))

    extr = look_at_camera(rng)
    rot, trans = extr[:3, :3], extr[:3, 3]
    joints_cam = joints @ rot.T + trans
    verts_cam = vertices @ rot.T + trans
    j0 = joints[0] - transl                      # the shaped template's wrist (posed wrist - transl)
    orient_cam, transl_cam = apply_rigid(global_orient, transl, j0, rot, trans)
    hand_rot_cam = axis_angle_to_matrix(orient_cam)
    affine = extr @ np.diag([scale, scale, scale, 1.0])

    if hand_components is None:
        pca_pose = np.zeros(45)
    else:
        comps = np.asarray(hand_components, dtype=np.float64)
        if comps.shape != (45, 45):
            raise ValueError(f"hand_components must have shape (45, 45), got {comps.shape}")
        pca_pose = np.linalg.lstsq(comps.T, hand_pose, rcond=None)[0]

    calib = camera_intrinsics()
    pix = (joints_cam @ blender_to_opencv().T) @ calib.T
    coords_2d = pix[:, :2] / pix[:, 2:3]

    # absolute without following links (a relative path is taken from the cwd), so a tree of
    # links into a cache (DVC's symlink cache type) gives the path in the tree, not in the cache
    mesh = Path(os.path.abspath(grasp.object_mesh))
    try:  # relative to the dataset root, so the dataset can move with its objects
        obj_path = os.path.relpath(mesh, dataset_root(path))   # relpath makes both absolute, links kept
    except ValueError:  # on another drive (Windows): keep it absolute
        obj_path = str(mesh)
    meta = {
        "side": grasp.side,
        "coords_3d": ours_to_obman_joints(joints_cam),
        "verts_3d": verts_cam,
        "hand_pose": np.concatenate([matrix_to_axis_angle(hand_rot_cam), hand_pose]),
        "pca_pose": pca_pose,
        "hand_trans": transl_cam,
        "hand_global_rot": hand_rot_cam,
        "shape": betas,
        "affine_transform": affine,
        "obj_path": obj_path,
        "class_id": grasp.object_name,
        "sample_id": grasp.object_name,
        "obj_scale": scale,
        "grasp_quality": 0.0,
        "grasp_epsilon": 0.0,
        "grasp_volume": 0.0,
        "cam_extr": extr,
        "cam_calib": calib,
        "coords_2d": coords_2d,
        "synthetic": True,
    }
    atomic_write_bytes(path, pickle.dumps(meta, protocol=2))
    return path
