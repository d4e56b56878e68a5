"""A hand's global pose recovered from its joints: ObMan files do not hold a usable one."""

from __future__ import annotations

import numpy as np
import torch

from pipeline.geometry.kabsch import rigid_motion
from pipeline.geometry.rotations import matrix_to_axis_angle
from pipeline.hand.layer import HandModel


def check_hand_layer(model: HandModel) -> None:
    """ValueError unless ``model`` takes a 45-D axis-angle pose with flat_hand_mean=True."""
    if model.num_pca_comps is not None or not model.flat_hand_mean:
        raise ValueError("the hand model must take a 45-D axis-angle pose with flat_hand_mean=True "
                         "(load_hand_model(path, side) with the default options)")


def pose_hand(model: HandModel, global_orient: np.ndarray, hand_pose45: np.ndarray,
              betas: np.ndarray, transl: np.ndarray):
    """Pose one hand: inputs (3,), (45,), (S,), (3,) -> numpy (vertices (V,3), joints (21,3))."""
    dtype = model.v_template.dtype

    def t(x):
        return torch.as_tensor(np.asarray(x, dtype=np.float64)[None], dtype=dtype)

    with torch.no_grad():
        out = model(t(global_orient), t(hand_pose45), t(betas), t(transl))
    return out.vertices[0].double().numpy(), out.joints[0].double().numpy()


def fit_global_pose(model: HandModel, hand_pose45: np.ndarray, betas: np.ndarray,
                    joints21: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Closed-form global pose of a hand whose articulation and shape are known.

    model: the layer for the hand's side (45-D pose, flat_hand_mean=True); hand_pose45
    (45,) axis-angle; betas (S,); joints21 (21,3) metres, in our joint order. Poses the
    hand with zero global orientation and translation (joints x, wrist x_0 = the shaped
    template's wrist j0), fits ``joints21 ~ R x + t`` (Kabsch), and since MANO rotates about
    j0 (``v = R (x - j0) + j0 + transl``) returns global_orient = axis-angle of R (3,) and
    transl = ``t + R j0 - j0`` (3,).
    """
    check_hand_layer(model)
    _, x = pose_hand(model, np.zeros(3), hand_pose45, betas, np.zeros(3))
    rotation, t = rigid_motion(x, joints21)
    j0 = x[0]
    return matrix_to_axis_angle(rotation), t + rotation @ j0 - j0
