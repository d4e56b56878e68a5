"""The trivial baseline: the mean training pose placed at the given wrist."""

from __future__ import annotations

import numpy as np
import torch

from pipeline.hand.layer import HandModel


def rest_wrist(hand: HandModel, betas: np.ndarray | None = None) -> np.ndarray:
    """The hand's wrist joint at rest (3,) float64, metres: zero shape, or ``betas`` (S,)."""
    zeros = hand.v_template.new_zeros
    shape = None if betas is None else torch.as_tensor(np.asarray(betas), dtype=hand.v_template.dtype)[None]
    with torch.no_grad():
        return hand(zeros(1, 3), zeros(1, 45), shape).joints[0, 0].double().numpy()


def mean_pose_parameters(hand: HandModel, mean_pose: np.ndarray, wrist_pos: np.ndarray, global_orient: np.ndarray,
                         betas: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The trivial baseline: the ``mean_pose`` (45,) articulation, zero shape (or the given
    ``betas`` (S,)), placed with its wrist joint at wrist_pos (T,3) under global_orient (T,3)
    -> global_orient (T,3), hand_pose (T,45), betas (10,), transl (T,3). (MANO rotates about
    the wrist joint, so the wrist sits at its rest position + transl whatever the rotation.)"""
    pose = np.broadcast_to(np.asarray(mean_pose, np.float64), (len(wrist_pos), 45)).copy()
    shape = np.zeros(hand.num_betas) if betas is None else np.asarray(betas, np.float64)
    return np.asarray(global_orient, np.float64), pose, shape, wrist_pos - rest_wrist(hand, betas)
