"""Moving a MANO hand rigidly: MANO rotates about the shaped template's wrist joint.

A hand with global rotation R_h (axis-angle ``global_orient``) and translation ``transl``
maps rest-pose points as ``x -> R_h (x - j0) + j0 + transl`` (j0 = the wrist joint of the
shaped template). Applying a rigid motion ``y -> R y + t`` to that hand gives global
rotation ``R R_h`` and translation ``R (j0 + transl) + t - j0``.
"""

from __future__ import annotations

import numpy as np

from pipeline.geometry.rotations import axis_angle_to_matrix, matrix_to_axis_angle


def wrist_joint(j_regressor: np.ndarray, template: np.ndarray) -> np.ndarray:
    """(3,) rest wrist joint of a shaped template (V,3), with the model's (16,V) regressor."""
    return j_regressor[0] @ template


def apply_rigid(global_orient: np.ndarray, transl: np.ndarray, root: np.ndarray,
                rotation: np.ndarray, translation: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Hand parameters after the rigid motion ``y -> rotation @ y + translation``.

    global_orient (...,3), transl (...,3), root (3,) wrist joint of the shaped template,
    rotation (...,3,3), translation (...,3) (broadcast together). Returns (global_orient,
    transl) with the input's leading shape.
    """
    r_hand = axis_angle_to_matrix(np.asarray(global_orient, dtype=np.float64))
    new_orient = matrix_to_axis_angle(rotation @ r_hand)
    new_transl = np.einsum("...ij,...j->...i", rotation, root + transl) + translation - root
    return new_orient, new_transl


def hand_to_frame(global_orient: np.ndarray, transl: np.ndarray, root: np.ndarray,
                  rotation: np.ndarray, translation: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The inverse: express a world hand in the frame whose pose is (rotation, translation)."""
    inv = np.swapaxes(rotation, -1, -2)
    return apply_rigid(global_orient, transl, root, inv, -np.einsum("...ij,...j->...i", inv, translation))
