"""Rotation conversions, SLERP and left/right mirroring, batched over leading dimensions.

Every function takes torch tensors or numpy arrays (the result has the input's type and
dtype) and is differentiable for tensors. Conventions:

- axis-angle: ``(..., 3)``, direction = axis, norm = angle in radians (right-handed).
- matrix: ``(..., 3, 3)``, acting on column vectors (``p' = R @ p``).
- quaternion: ``(..., 4)`` as ``(w, x, y, z)``; scipy's ``as_quat()`` is ``(x, y, z, w)``.
- 6-D: ``(..., 6)`` = the first two rows of the matrix, i.e. its first six entries in
  row-major order (the trajectory feature's convention); Gram-Schmidt maps back.
- mirroring: the reflection ``M = diag(-1, 1, 1)`` (x -> -x) turns a right hand into a left
  one: points ``p -> M p``, rotations ``R -> M R M``, axis-angle ``(x, y, z) -> (x, -y, -z)``.
"""

from __future__ import annotations

import functools
from typing import Callable

import numpy as np
import torch

_SMALL_ANGLE = 1e-4


def _numpy_in_numpy_out(fn: Callable) -> Callable:
    """Let a torch function take numpy arrays: convert in, run, convert back."""

    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        if not any(isinstance(a, np.ndarray) for a in args):
            return fn(*args, **kwargs)
        targs = [torch.from_numpy(np.ascontiguousarray(a)) if isinstance(a, np.ndarray) else a
                 for a in args]
        out = fn(*targs, **kwargs)
        if isinstance(out, tuple):
            return tuple(o.detach().cpu().numpy() for o in out)
        return out.detach().cpu().numpy()

    return wrapper


@_numpy_in_numpy_out
def axis_angle_to_matrix(axis_angle: torch.Tensor) -> torch.Tensor:
    """Rodrigues' formula. ``(..., 3)`` radians -> ``(..., 3, 3)``; exact near zero angle."""
    theta2 = (axis_angle * axis_angle).sum(-1, keepdim=True)
    small = theta2 < _SMALL_ANGLE**2
    theta2_safe = torch.where(small, torch.ones_like(theta2), theta2)
    theta = theta2_safe.sqrt()
    # sin(t)/t and (1-cos t)/t^2 with their Taylor series at small angles
    a = torch.where(small, 1 - theta2 / 6, torch.sin(theta) / theta)
    b = torch.where(small, 0.5 - theta2 / 24, (1 - torch.cos(theta)) / theta2_safe)
    k = _skew(axis_angle)
    eye = torch.eye(3, dtype=axis_angle.dtype, device=axis_angle.device).expand(k.shape)
    return eye + a[..., None] * k + b[..., None] * (k @ k)


def _skew(v: torch.Tensor) -> torch.Tensor:
    """``(..., 3)`` -> ``(..., 3, 3)`` cross-product matrix ``[v]_x``."""
    x, y, z = v.unbind(-1)
    zero = torch.zeros_like(x)
    return torch.stack([zero, -z, y, z, zero, -x, -y, x, zero], -1).reshape(v.shape + (3,))


@_numpy_in_numpy_out
def quaternion_to_matrix(quat: torch.Tensor) -> torch.Tensor:
    """``(..., 4)`` ``(w, x, y, z)`` (any norm > 0) -> ``(..., 3, 3)``."""
    q = quat / quat.norm(dim=-1, keepdim=True)
    w, x, y, z = q.unbind(-1)
    return torch.stack([
        1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w),
        2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w),
        2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y),
    ], -1).reshape(q.shape[:-1] + (3, 3))


@_numpy_in_numpy_out
def matrix_to_quaternion(matrix: torch.Tensor) -> torch.Tensor:
    """``(..., 3, 3)`` rotation -> ``(..., 4)`` unit ``(w, x, y, z)`` with ``w >= 0``.

    Shepperd's method: of the four algebraically equivalent solutions, use the one whose
    pivot (4w^2, 4x^2, 4y^2 or 4z^2) is largest, which keeps it well conditioned.
    """
    m = matrix
    m00, m01, m02 = m[..., 0, 0], m[..., 0, 1], m[..., 0, 2]
    m10, m11, m12 = m[..., 1, 0], m[..., 1, 1], m[..., 1, 2]
    m20, m21, m22 = m[..., 2, 0], m[..., 2, 1], m[..., 2, 2]
    pivots = torch.stack([
        1 + m00 + m11 + m22, 1 + m00 - m11 - m22, 1 - m00 + m11 - m22, 1 - m00 - m11 + m22,
    ], -1)
    # each row: 4 * (pivot component) * (w, x, y, z)
    candidates = torch.stack([
        torch.stack([pivots[..., 0], m21 - m12, m02 - m20, m10 - m01], -1),
        torch.stack([m21 - m12, pivots[..., 1], m10 + m01, m02 + m20], -1),
        torch.stack([m02 - m20, m10 + m01, pivots[..., 2], m21 + m12], -1),
        torch.stack([m10 - m01, m02 + m20, m21 + m12, pivots[..., 3]], -1),
    ], -2)
    best = pivots.argmax(-1)
    chosen = torch.gather(candidates, -2, best[..., None, None].expand(best.shape + (1, 4)))[..., 0, :]
    q = chosen / chosen.norm(dim=-1, keepdim=True)
    return torch.where(q[..., :1] < 0, -q, q)


@_numpy_in_numpy_out
def axis_angle_to_quaternion(axis_angle: torch.Tensor) -> torch.Tensor:
    """``(..., 3)`` radians -> ``(..., 4)`` unit ``(w, x, y, z)``."""
    theta2 = (axis_angle * axis_angle).sum(-1, keepdim=True)
    small = theta2 < _SMALL_ANGLE**2
    theta = torch.where(small, torch.ones_like(theta2), theta2).sqrt()
    half_sinc = torch.where(small, 0.5 - theta2 / 48, torch.sin(theta / 2) / theta)
    w = torch.where(small, 1 - theta2 / 8, torch.cos(theta / 2))
    return torch.cat([w, axis_angle * half_sinc], -1)


@_numpy_in_numpy_out
def quaternion_to_axis_angle(quat: torch.Tensor) -> torch.Tensor:
    """``(..., 4)`` ``(w, x, y, z)`` -> ``(..., 3)`` with angle in ``[0, pi]``."""
    q = quat / quat.norm(dim=-1, keepdim=True)
    q = torch.where(q[..., :1] < 0, -q, q)
    w, v = q[..., :1], q[..., 1:]
    s2 = (v * v).sum(-1, keepdim=True)
    small = s2 < _SMALL_ANGLE**2
    s = torch.where(small, torch.ones_like(s2), s2).sqrt()
    angle = 2 * torch.atan2(s, w)
    # angle / s with s = sin(angle/2); as s -> 0 (w -> 1): 2 / w * (1 - s^2 / (3 w^2))
    factor = torch.where(small, 2 / w * (1 - s2 / (3 * w * w)), angle / s)
    return v * factor


def matrix_to_axis_angle(matrix):
    """``(..., 3, 3)`` -> ``(..., 3)`` with angle in ``[0, pi]`` (via quaternions)."""
    return quaternion_to_axis_angle(matrix_to_quaternion(matrix))


@_numpy_in_numpy_out
def matrix_to_rotation_6d(matrix: torch.Tensor) -> torch.Tensor:
    """``(..., 3, 3)`` -> ``(..., 6)``: the first two rows, i.e. the first six row-major entries."""
    return matrix[..., :2, :].reshape(matrix.shape[:-2] + (6,))


@_numpy_in_numpy_out
def rotation_6d_to_matrix(d6: torch.Tensor) -> torch.Tensor:
    """``(..., 6)`` -> ``(..., 3, 3)`` by Gram-Schmidt on the two given rows."""
    a1, a2 = d6[..., :3], d6[..., 3:]
    b1 = a1 / a1.norm(dim=-1, keepdim=True)
    a2 = a2 - (b1 * a2).sum(-1, keepdim=True) * b1
    b2 = a2 / a2.norm(dim=-1, keepdim=True)
    b3 = torch.linalg.cross(b1, b2, dim=-1)
    return torch.stack([b1, b2, b3], -2)


@_numpy_in_numpy_out
def quaternion_slerp(q0: torch.Tensor, q1: torch.Tensor, t) -> torch.Tensor:
    """Spherical linear interpolation along the shorter arc.

    q0, q1: ``(..., 4)`` unit ``(w, x, y, z)``; t: float or tensor broadcastable to ``(...)``
    (0 gives q0, 1 gives q1). Returns ``(..., 4)`` unit quaternions.
    """
    t = torch.as_tensor(t, dtype=q0.dtype, device=q0.device).unsqueeze(-1)
    dot = (q0 * q1).sum(-1, keepdim=True)
    q1 = torch.where(dot < 0, -q1, q1)
    dot = dot.abs().clamp(max=1.0)
    near = dot > 1 - 1e-7
    omega = torch.acos(torch.where(near, torch.zeros_like(dot), dot))
    sin_omega = torch.where(near, torch.ones_like(omega), torch.sin(omega))
    w0 = torch.where(near, 1 - t, torch.sin((1 - t) * omega) / sin_omega)
    w1 = torch.where(near, t, torch.sin(t * omega) / sin_omega)
    q = w0 * q0 + w1 * q1
    return q / q.norm(dim=-1, keepdim=True)


def slerp_axis_angle(aa0, aa1, t):
    """SLERP between axis-angle rotations ``(..., 3)``; see :func:`quaternion_slerp` for t."""
    return quaternion_to_axis_angle(
        quaternion_slerp(axis_angle_to_quaternion(aa0), axis_angle_to_quaternion(aa1), t))


@_numpy_in_numpy_out
def minimal_rotation(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """The smallest rotation taking direction ``a`` to direction ``b``.

    a, b: ``(..., 3)`` non-zero vectors (any length). Returns ``(..., 3, 3)`` R with
    ``R a/|a| = b/|b|``; its axis is ``a x b`` (for opposite vectors, any axis
    perpendicular to a; the angle is then pi).
    """
    a = a / a.norm(dim=-1, keepdim=True)
    b = b / b.norm(dim=-1, keepdim=True)
    axis = torch.linalg.cross(a, b, dim=-1)
    sin = axis.norm(dim=-1, keepdim=True)
    cos = (a * b).sum(-1, keepdim=True)
    angle = torch.atan2(sin, cos)
    opposite = (cos < 0) & (sin < 1e-9)
    # for opposite vectors pick the axis perpendicular to a from its smallest component
    helper = torch.zeros_like(a)
    helper.scatter_(-1, a.abs().argmin(-1, keepdim=True), 1.0)
    perp = torch.linalg.cross(a, helper, dim=-1)
    perp = perp / perp.norm(dim=-1, keepdim=True)
    safe_sin = torch.where(sin > 0, sin, torch.ones_like(sin))
    unit_axis = torch.where(opposite, perp, axis / safe_sin)
    return axis_angle_to_matrix(unit_axis * angle)


_MIRROR_AXIS_ANGLE = (1.0, -1.0, -1.0)


def mirror_points(points):
    """``(..., 3)`` points or directions, x -> -x (right hand <-> left hand)."""
    sign = _like(points, (-1.0, 1.0, 1.0))
    return points * sign


def mirror_axis_angle(axis_angle):
    """``(..., 3)`` axis-angle of R -> that of ``M R M``: ``(x, y, z) -> (x, -y, -z)``."""
    return axis_angle * _like(axis_angle, _MIRROR_AXIS_ANGLE)


def mirror_matrix(matrix):
    """``(..., 3, 3)`` R -> ``M R M`` with ``M = diag(-1, 1, 1)``."""
    s = _like(matrix, (-1.0, 1.0, 1.0))
    return matrix * s[:, None] * s[None, :]


def _like(ref, values):
    if isinstance(ref, np.ndarray):
        return np.asarray(values, dtype=ref.dtype)
    return torch.as_tensor(values, dtype=ref.dtype, device=ref.device)
