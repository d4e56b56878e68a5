"""Temporal resampling of per-frame values: linear for positions, SLERP for rotations.

:func:`resample_weights` says where the output frames fall among the input frames; the
others interpolate arrays at those weights. Used by the frames stage (a record to the
model's rate) and by ``gears predict`` (the input to the model's rate and the fitted hand
back to the input's). Not to be confused with :func:`pipeline.geometry.rotations.slerp_axis_angle`,
which interpolates between two given rotations.
"""

from __future__ import annotations

import numpy as np
import torch

from pipeline.geometry.rotations import (axis_angle_to_matrix, matrix_to_axis_angle, matrix_to_quaternion,
                                         quaternion_slerp, quaternion_to_matrix)


def resample_weights(n_in: int, fps_in: float, fps_out: float, n_out: int | None = None
                     ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Where output frames at times k/fps_out fall among n_in input frames at fps_in.

    n_out: output frames (default: those within the input's duration; later ones are held at
    the last input frame). Returns lo, hi (n_out,) int input frames, s (n_out,) in [0, 1]
    (output = x[lo] + s (x[hi] - x[lo])) and nearest (n_out,) int, the nearest input frame.
    """
    if n_out is None:
        n_out = int(np.floor((n_in - 1) * fps_out / fps_in + 1e-9)) + 1
    pos = np.arange(n_out) * fps_in / fps_out
    lo = np.minimum(np.floor(pos + 1e-9).astype(int), n_in - 1)
    hi = np.minimum(lo + 1, n_in - 1)
    s = np.clip(pos - lo, 0.0, 1.0)
    s[np.abs(s) < 1e-9] = 0.0
    return lo, hi, s, np.minimum(np.rint(pos).astype(int), n_in - 1)


def lerp_frames(x: np.ndarray, lo: np.ndarray, hi: np.ndarray, s: np.ndarray) -> np.ndarray:
    """x (T,...) linearly interpolated at (lo, hi, s) of :func:`resample_weights`."""
    return x[lo] + (x[hi] - x[lo]) * s.reshape((-1,) + (1,) * (x.ndim - 1))


def slerp_matrices(mats: np.ndarray, lo: np.ndarray, hi: np.ndarray, s: np.ndarray) -> np.ndarray:
    """Rotations (T,...,3,3) interpolated by SLERP at (lo, hi, s) -> (len(lo),...,3,3) float64."""
    q = matrix_to_quaternion(torch.as_tensor(mats, dtype=torch.float64))
    w = torch.as_tensor(s, dtype=torch.float64).reshape((-1,) + (1,) * (q.dim() - 2))
    return quaternion_to_matrix(quaternion_slerp(q[lo], q[hi], w)).numpy()


def slerp_axis_angle(x: np.ndarray, lo: np.ndarray, hi: np.ndarray, s: np.ndarray) -> np.ndarray:
    """Axis-angle rotations (T,...,3) interpolated by SLERP -> (len(lo),...,3) float64."""
    return matrix_to_axis_angle(slerp_matrices(axis_angle_to_matrix(x.astype(np.float64)), lo, hi, s))
