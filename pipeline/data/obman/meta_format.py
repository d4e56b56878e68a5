"""The ObMan meta file format: layout, keys, joint order and camera frame.

Layout: ``obman/{split}/meta/{idx:08d}.pkl``, one static grasp per file. Every 3-D value is
in ObMan's Blender camera frame (x right, y up, -z forward, metres); the reader converts it
to the OpenCV camera frame (x right, y down, z forward) with ``diag(1, -1, -1)``.

Keys, as written by :func:`pipeline.data.obman.meta_writer.write_obman_meta` (``*`` = read by
:func:`pipeline.data.obman.meta_reader.read_obman_meta`):

- ``side``\\* 'right' | 'left'.
- ``coords_3d``\\* (21,3) joints in ObMan's order (wrist; thumb, index, middle, ring, pinky,
  each base to tip; see :data:`OBMAN_FROM_OURS`).
- ``verts_3d``\\* (V,3) hand vertices.
- ``hand_pose``\\* (48,) = 3 global + 45 articulation (axis-angle, ``flat_hand_mean=True``).
  The global part written here is the hand's global orientation **in the Blender camera
  frame**; real ObMan's is in GraspIt's frame (and real files often hold only the 45-D
  part), so the reader never trusts it: it recovers the global pose from the joints.
- ``pca_pose``\\* (45,) coefficients with ``pca_pose @ hands_components == hand_pose[3:]``
  when the writer is given the model's components, else zeros.
- ``hand_trans`` (3,) MANO ``transl`` that, with ``hand_pose`` and ``shape``, poses the hand
  in the Blender camera frame (our layer's convention; not read back).
- ``hand_global_rot`` (3,3) the rotation matrix of ``hand_pose[:3]``.
- ``shape``\\* (10,) betas.
- ``affine_transform``\\* (4,4) object-model frame -> Blender camera, object scale included:
  ``A[:3,:3] = s R``.
- ``obj_path``\\* the object's mesh (synthetic files: relative to the dataset root, the folder
  holding ``{split}/``); ``class_id``\\*, ``sample_id``\\* (synthetic: both the object name).
- ``obj_scale`` s; ``grasp_quality``, ``grasp_epsilon``, ``grasp_volume``: 0.0 in synthetic
  files (GraspIt's quality measures are not computed for our grasps).
- render fields: ``cam_extr`` (4,4) world (the grasp's object frame, metres) -> Blender
  camera; ``cam_calib`` (3,3) pinhole intrinsics (480 px focal, 256 x 256 image) acting on
  OpenCV-frame points; ``coords_2d`` (21,2) the joints' pixel coordinates. (ObMan's own
  loaders use the name ``cam_extr`` for the fixed Blender -> OpenCV flip; our reader reads
  none of these.)
- ``synthetic`` True (only in our files).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

# ObMan joint k is our joint OBMAN_FROM_OURS[k]. Ours: 0 wrist; 1-3 index; 4-6 middle;
# 7-9 pinky; 10-12 ring; 13-15 thumb; 16-20 tips thumb, index, middle, ring, pinky.
OBMAN_FROM_OURS = (0, 13, 14, 15, 16, 1, 2, 3, 17, 4, 5, 6, 18, 10, 11, 12, 19, 7, 8, 9, 20)
# our joint k is ObMan joint OURS_FROM_OBMAN[k]
OURS_FROM_OBMAN = tuple(int(i) for i in np.argsort(OBMAN_FROM_OURS))

OBMAN_FPS = 30.0  # nominal: a meta file is one static frame

REQUIRED_KEYS = ("side", "coords_3d", "verts_3d", "hand_pose", "pca_pose", "shape",
                 "affine_transform", "obj_path", "class_id", "sample_id")
ARTICULATIONS = ("hand_pose", "pca_pose")


def blender_to_opencv() -> np.ndarray:
    """(3,3) ``diag(1, -1, -1)``: Blender camera coordinates -> OpenCV camera coordinates
    (its own inverse; a proper rotation, so hand and object poses stay rotations)."""
    return np.diag([1.0, -1.0, -1.0])


def ours_to_obman_joints(joints: np.ndarray) -> np.ndarray:
    """(...,21,3) in our joint order -> (...,21,3) in ObMan's ``coords_3d`` order."""
    return np.asarray(joints)[..., list(OBMAN_FROM_OURS), :]


def obman_to_ours_joints(joints: np.ndarray) -> np.ndarray:
    """(...,21,3) in ObMan's ``coords_3d`` order -> (...,21,3) in our joint order."""
    return np.asarray(joints)[..., list(OURS_FROM_OBMAN), :]


def dataset_root(meta_path: Path) -> Path:
    """``root/{split}/meta/x.pkl`` -> ``root``."""
    return meta_path.parent.parent.parent
