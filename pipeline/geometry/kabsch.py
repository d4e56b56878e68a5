"""Kabsch: the least-squares rotation (and rigid motion) between two point sets."""

from __future__ import annotations

import numpy as np
import torch


def kabsch_rotation(source, target):
    """Rotation R (det +1) minimising ``sum_i |R s_i - t_i|^2`` over point sets already
    centred at the origin (N >= 3 points, not collinear).

    numpy: source, target (N,3) -> (3,3) float64. torch: source (P,3) or (B,P,3), target
    (B,P,3) -> (B,3,3), batched and differentiable. Both take the SVD of the
    cross-covariance and flip its last singular direction when the product would be a
    reflection; each branch keeps the float operations (covariance orientation, LAPACK
    routine) its callers always used, so their outputs stay byte-identical.
    """
    if isinstance(target, torch.Tensor):
        source = source.expand_as(target)
        cov = target.transpose(-1, -2) @ source  # sum_i t_i s_i^T
        u, _, vh = torch.linalg.svd(cov)
        d = torch.sign(torch.linalg.det(u @ vh))
        fix = torch.diag_embed(torch.stack([torch.ones_like(d), torch.ones_like(d), d], -1))
        return u @ fix @ vh
    h = source.T @ target  # sum_i s_i t_i^T
    u, _, vt = np.linalg.svd(h)
    d = np.sign(np.linalg.det(vt.T @ u.T)) or 1.0
    return vt.T @ np.diag([1.0, 1.0, d]) @ u.T


def rigid_motion(source: np.ndarray, target: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Least-squares rigid motion: rotation R (3,3) (det +1) and t (3,) minimising
    ``sum |R source_i + t - target_i|^2``. source, target (N,3), N >= 3 not collinear;
    float64."""
    source = np.asarray(source, dtype=np.float64)
    target = np.asarray(target, dtype=np.float64)
    cs, ct = source.mean(0), target.mean(0)
    rotation = kabsch_rotation(source - cs, target - ct)
    return rotation, ct - rotation @ cs
