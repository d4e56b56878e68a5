"""Rotation conversions, SLERP and mirroring against scipy.spatial.transform."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from scipy.spatial.transform import Rotation, Slerp

from pipeline.geometry import rotations as rot


@pytest.fixture
def rotvecs():
    rng = np.random.default_rng(0)
    big = rng.normal(size=(500, 3))
    big *= (rng.uniform(0, np.pi * 0.999, 500) / np.linalg.norm(big, axis=1))[:, None]
    tiny = rng.normal(size=(20, 3)) * 1e-7
    return np.concatenate([big, tiny, np.zeros((1, 3))])


def _wxyz(r: Rotation) -> np.ndarray:
    q = r.as_quat()[:, [3, 0, 1, 2]]
    return q * np.where(q[:, :1] < 0, -1, 1)


def test_axis_angle_matrix_quaternion_vs_scipy(rotvecs):
    ref = Rotation.from_rotvec(rotvecs)
    np.testing.assert_allclose(rot.axis_angle_to_matrix(rotvecs), ref.as_matrix(), atol=1e-12)
    np.testing.assert_allclose(rot.matrix_to_quaternion(ref.as_matrix()), _wxyz(ref), atol=1e-12)
    np.testing.assert_allclose(rot.axis_angle_to_quaternion(rotvecs), _wxyz(ref), atol=1e-12)
    np.testing.assert_allclose(rot.quaternion_to_matrix(_wxyz(ref)), ref.as_matrix(), atol=1e-12)
    np.testing.assert_allclose(rot.matrix_to_axis_angle(ref.as_matrix()), rotvecs, atol=1e-10)
    np.testing.assert_allclose(rot.quaternion_to_axis_angle(_wxyz(ref)), rotvecs, atol=1e-10)


def test_rotation_6d_round_trip_and_layout(rotvecs):
    m = rot.axis_angle_to_matrix(rotvecs)
    d6 = rot.matrix_to_rotation_6d(m)
    np.testing.assert_array_equal(d6, m.reshape(-1, 9)[:, :6])  # first six row-major entries
    np.testing.assert_allclose(rot.rotation_6d_to_matrix(d6), m, atol=1e-12)
    noisy = d6 + 0.01 * np.random.default_rng(1).normal(size=d6.shape)
    r = rot.rotation_6d_to_matrix(noisy)
    np.testing.assert_allclose(r @ np.swapaxes(r, -1, -2), np.broadcast_to(np.eye(3), r.shape), atol=1e-12)
    np.testing.assert_allclose(np.linalg.det(r), 1.0, atol=1e-12)


@pytest.mark.parametrize("t", [0.0, 0.25, 0.5, 0.9, 1.0])
def test_slerp_vs_scipy(rotvecs, t):
    a, b = rotvecs[:100], rotvecs[100:200]
    ours = rot.slerp_axis_angle(a, b, t)
    for i in range(0, 100, 7):
        ref = Slerp([0, 1], Rotation.from_rotvec([a[i], b[i]]))([t])
        np.testing.assert_allclose(rot.axis_angle_to_matrix(ours[i]), ref.as_matrix()[0], atol=1e-10)


def test_slerp_per_element_times_and_nearby_rotations():
    q0 = rot.axis_angle_to_quaternion(np.array([[0.1, 0.2, 0.3], [0.0, 0.0, 1e-9]]))
    q1 = rot.axis_angle_to_quaternion(np.array([[0.1, 0.2, 0.3 + 1e-9], [0.0, 0.0, 2e-9]]))
    out = rot.quaternion_slerp(q0, q1, np.array([0.5, 0.5]))
    assert np.isfinite(out).all()
    np.testing.assert_allclose(np.linalg.norm(out, axis=1), 1.0)


def test_minimal_rotation_aligns_and_is_minimal():
    rng = np.random.default_rng(2)
    a, b = rng.normal(size=(200, 3)), rng.normal(size=(200, 3))
    r = rot.minimal_rotation(a, b)
    an, bn = a / np.linalg.norm(a, axis=1, keepdims=True), b / np.linalg.norm(b, axis=1, keepdims=True)
    np.testing.assert_allclose(np.einsum("nij,nj->ni", r, an), bn, atol=1e-12)
    angle = np.linalg.norm(rot.matrix_to_axis_angle(r), axis=1)
    np.testing.assert_allclose(angle, np.arccos(np.clip((an * bn).sum(1), -1, 1)), atol=1e-9)
    # the rotation axis is perpendicular to both (no twist)
    axis = rot.matrix_to_axis_angle(r)
    np.testing.assert_allclose((axis * an).sum(1), 0, atol=1e-9)
    flipped = rot.minimal_rotation(np.array([0.0, 0.0, 2.0]), np.array([0.0, 0.0, -1.0]))
    np.testing.assert_allclose(flipped @ np.array([0.0, 0.0, 1.0]), [0, 0, -1], atol=1e-12)


def test_mirroring_is_consistent(rotvecs):
    m = rot.axis_angle_to_matrix(rotvecs)
    np.testing.assert_allclose(rot.mirror_matrix(m), rot.axis_angle_to_matrix(rot.mirror_axis_angle(rotvecs)),
                               atol=1e-12)
    M = np.diag([-1.0, 1.0, 1.0])
    np.testing.assert_allclose(rot.mirror_matrix(m), M @ m @ M, atol=1e-15)
    p = np.random.default_rng(3).normal(size=(len(rotvecs), 3))
    # mirroring commutes with rotating: M (R p) == (M R M)(M p)
    np.testing.assert_allclose(rot.mirror_points(np.einsum("nij,nj->ni", m, p)),
                               np.einsum("nij,nj->ni", rot.mirror_matrix(m), rot.mirror_points(p)), atol=1e-12)


def test_torch_types_batches_and_gradients():
    aa = torch.zeros(2, 5, 3, dtype=torch.float32, requires_grad=True)
    m = rot.axis_angle_to_matrix(aa)
    assert m.shape == (2, 5, 3, 3) and m.dtype == torch.float32
    (m * torch.arange(9.0).reshape(3, 3)).sum().backward()
    assert torch.isfinite(aa.grad).all() and aa.grad.abs().sum() > 0  # skew part has a gradient at 0
    q = rot.matrix_to_quaternion(m.detach().double())
    assert q.dtype == torch.float64 and q.shape == (2, 5, 4)
