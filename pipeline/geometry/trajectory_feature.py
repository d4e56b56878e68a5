"""The 252-value trajectory feature of the Joint Initialization Network's input.

Per frame, over 21 frames at offsets -30..30 step 3 (at 30 fps: ±1 s at 10 Hz), in the
current wrist frame: the displacement from the wrist to the object's nearest surface point,
the wrist's displacement and its relative rotation (6-D). Computed alike by the frames stage
(training data) and ``gears predict`` (inference).
"""

from __future__ import annotations

import numpy as np

from pipeline.geometry.object_field import ObjectField
from pipeline.geometry.object_frame import to_object_frame
from pipeline.geometry.rotations import matrix_to_rotation_6d

TRAJ_OFFSETS = np.arange(-30, 31, 3)   # frames at 30 fps: 10 past, current, 10 future (±1 s at 10 Hz)
TRAJ_DIM = len(TRAJ_OFFSETS) * 12       # 252


def nearest_object_points(field: ObjectField, wrist_pos: np.ndarray, object_rot: np.ndarray,
                          object_transl: np.ndarray, mirrored: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """The object surface point nearest each frame's wrist, world (T,3), and its distance (T,) m.

    field: the object's mesh in its own (unmirrored) frame; wrist_pos (T,3) world;
    object_rot (T,3,3), object_transl (T,3): object pose (of the mesh mirrored by x -> -x
    when ``mirrored``)."""
    field = field.mirrored() if mirrored else field
    nearest_obj, dist = field.closest_points(to_object_frame(wrist_pos, object_rot, object_transl))
    return np.einsum("tij,tj->ti", object_rot, nearest_obj) + object_transl, dist


def trajectory_features(wrist_pos: np.ndarray, wrist_rot: np.ndarray, nearest_point: np.ndarray) -> np.ndarray:
    """The 252-value trajectory feature of each frame of one segment.

    wrist_pos (T,3), wrist_rot (T,3,3) world; nearest_point (T,3): the object surface point
    nearest each frame's wrist, world. For frame i and each j = clamp(i + o, 0, T-1),
    o in -30..30 step 3: [R_i^T (n_j - w_j), R_i^T (w_j - w_i), 6-D of R_i^T R_j (first two
    rows)], concatenated over the 21 j in order -> (T,252) float32. Metres.
    """
    t = len(wrist_pos)
    j = np.clip(np.arange(t)[:, None] + TRAJ_OFFSETS[None, :], 0, t - 1)        # (T,21)
    rt = np.swapaxes(wrist_rot, -1, -2)[:, None]                                # (T,1,3,3)
    disp = (rt @ (nearest_point[j] - wrist_pos[j])[..., None])[..., 0]
    rel = (rt @ (wrist_pos[j] - wrist_pos[:, None])[..., None])[..., 0]
    rot6 = matrix_to_rotation_6d(rt @ wrist_rot[j])
    return np.concatenate([disp, rel, rot6], -1).reshape(t, TRAJ_DIM).astype(np.float32)
