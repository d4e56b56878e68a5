"""The trivial baseline: the mean training pose placed at the given wrist."""

from __future__ import annotations

import numpy as np
import torch

from pipeline.hand.layer import HandModel


def rest_wrist(hand: HandModel) -> np.ndarray:
    """The zero-shape hand's wrist joint at rest (3,) float64, metres."""
    zeros = hand.v_template.new_zeros
    with torch.no_grad():
        return hand(zeros(1, 3), zeros(1, 45)).joints[0, 0].double().numpy()


def mean_pose_parameters(hand: HandModel, mean_pose: np.ndarray, wrist_pos: np.ndarray, global_orient: np.ndarray
                         ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The trivial baseline: the ``mean_pose`` (45,) articulation, zero shape, placed with its
    wrist joint at wrist_pos (T,3) under global_orient (T,3) -> global_orient (T,3),
    hand_pose (T,45), betas (10,), transl (T,3). (MANO rotates about the wrist joint, so the
    wrist sits at its rest position + transl whatever the rotation.)"""
    pose = np.broadcast_to(np.asarray(mean_pose, np.float64), (len(wrist_pos), 45)).copy()
    return np.asarray(global_orient, np.float64), pose, np.zeros(hand.num_betas), wrist_pos - rest_wrist(hand)
