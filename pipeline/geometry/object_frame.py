"""Points between the world and the moving frames of a sequence, frame by frame: world points
into an object's frame (numpy or torch, one formula), a wrist's points into the world."""

from __future__ import annotations

import numpy as np


def to_object_frame(points, rotations, translations):
    """World points -> the object's frame at each frame: ``R_t^T (p - t_t)``, metres.

    points (T,...,3); rotations (T,3,3), translations (T,3): the object's poses (its point v
    is at ``R_t v + t_t`` in the world) -> (T,...,3). numpy arrays or torch tensors
    (differentiable); computed on row vectors as ``(p - t_t) @ R_t``, which numpy's and
    torch's matmul evaluate with the same float operations.
    """
    flat = points.reshape(points.shape[0], -1, 3)
    return ((flat - translations[:, None]) @ rotations).reshape(points.shape)


def wrist_to_world(points_local, wrist_pos, wrist_rot):
    """Points in the wrist's frame -> the world at each frame: ``R_t p + w_t``, metres.

    points_local (T,K,3); wrist_pos (T,3), wrist_rot (T,3,3): the wrist's poses (its frame's
    axes are the columns of R_t) -> (T,K,3). numpy arrays; the inverse of the wrist
    coordinates ``R_t^T (x - w_t)`` the sensors use (:mod:`pipeline.geometry.sensors`).
    """
    return np.einsum("tij,tkj->tki", wrist_rot, points_local) + wrist_pos[:, None]
