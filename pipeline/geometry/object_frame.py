"""World points into an object's frame, frame by frame (numpy or torch, one formula)."""

from __future__ import annotations


def to_object_frame(points, rotations, translations):
    """World points -> the object's frame at each frame: ``R_t^T (p - t_t)``, metres.

    points (T,...,3); rotations (T,3,3), translations (T,3): the object's poses (its point v
    is at ``R_t v + t_t`` in the world) -> (T,...,3). numpy arrays or torch tensors
    (differentiable); computed on row vectors as ``(p - t_t) @ R_t``, which numpy's and
    torch's matmul evaluate with the same float operations.
    """
    flat = points.reshape(points.shape[0], -1, 3)
    return ((flat - translations[:, None]) @ rotations).reshape(points.shape)
