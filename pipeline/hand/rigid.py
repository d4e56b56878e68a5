"""Moving a MANO hand rigidly: MANO rotates about the shaped template's wrist joint.

A hand with global rotation R_h (axis-angle ``global_orient``) and translation ``transl``
maps rest-pose points as ``x -> R_h (x - j0) + j0 + transl`` (j0 = the wrist joint of the
shaped template). Applying a rigid motion ``y -> R y + t`` to that hand gives global
rotation ``R R_h`` and translation ``R (j0 + transl) + t - j0``.
"""

from __future__ import annotations

import numpy as np

from pipeline.geometry.rotations import axis_angle_to_matrix, matrix_to_axis_angle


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

