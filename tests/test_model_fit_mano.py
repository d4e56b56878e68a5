"""MANO fitting: the reduced joint model, the start values and recovery of known parameters."""

from __future__ import annotations

import pytest
import torch

from model.fit_mano import FitInputError, JointModel, fit_mano, kabsch_rotation, posed_joints
from pipeline.geometry.rotations import axis_angle_to_matrix
from pipeline.hand.layer import HandModel


def _sequence(frames=30, seed=0, dtype=torch.float32):
    """Known shape, smoothly varying moderate poses (about 0.3 rad per component), a
    turning wrist and a moving hand."""
    g = torch.Generator().manual_seed(seed)
    betas = torch.randn(1, 10, generator=g, dtype=dtype) * 0.8
    p0, p1 = (torch.randn(45, generator=g, dtype=dtype) * 0.3 for _ in range(2))
    s = torch.linspace(0, 1, frames, dtype=dtype)[:, None]
    pose = (1 - s) * p0 + s * p1
    orient = torch.randn(3, generator=g, dtype=dtype) + s * torch.tensor([0.3, -0.2, 0.1], dtype=dtype)
    transl = torch.randn(3, generator=g, dtype=dtype) * 0.1 + s * torch.tensor([0.1, 0.05, 0.0], dtype=dtype)
    return betas, orient, pose, transl


def test_posed_joints_equal_the_hand_model(open_hand):
    hand = HandModel(open_hand, dtype=torch.float64)
    betas, orient, pose, transl = _sequence(8, seed=1, dtype=torch.float64)
    expected = hand(orient, pose, betas.expand(8, -1), transl).joints
    got = posed_joints(JointModel.from_hand(hand), betas, torch.cat([orient, pose], -1), transl)
    assert torch.allclose(got, expected, atol=1e-12)


def test_kabsch_recovers_a_rotation():
    g = torch.Generator().manual_seed(2)
    source = torch.randn(6, 3, generator=g, dtype=torch.float64)
    rot = axis_angle_to_matrix(torch.randn(4, 3, generator=g, dtype=torch.float64))
    target = (rot @ source.T).transpose(-1, -2)
    assert torch.allclose(kabsch_rotation(source, target), rot, atol=1e-10)


def test_fit_recovers_known_parameters(open_hand):
    hand = HandModel(open_hand)
    betas, orient, pose, transl = _sequence()
    truth = hand(orient, pose, betas.expand(30, -1), transl)
    fit = fit_mano(hand, truth.joints)
    err = (fit.joints - truth.joints).norm(dim=-1) * 1000
    assert err.mean() < 0.5 and err.max() < 1.0, (err.mean(), err.max())
    assert abs(fit.joint_error_mm - float(err.mean())) < 1e-4
    vert = (fit.vertices - truth.vertices).norm(dim=-1) * 1000
    assert vert.mean() < 3.0, vert.mean()
    assert fit.betas.shape == (10,) and fit.global_orient.shape == (30, 3)
    assert fit.hand_pose.shape == (30, 45) and fit.transl.shape == (30, 3)
    assert fit.vertices.shape == truth.vertices.shape
    # the returned parameters rebuild the returned mesh
    rebuilt = hand(fit.global_orient, fit.hand_pose, fit.betas.expand(30, -1), fit.transl)
    assert torch.allclose(rebuilt.vertices, fit.vertices)


def test_fit_from_the_flat_hand_with_adam_converges(open_hand):
    hand = HandModel(open_hand)
    betas, orient, pose, transl = _sequence(6, seed=3)
    orient = orient * 0.3  # the flat start is far: keep the wrist near its rest orientation
    truth = hand(orient, pose, betas.expand(6, -1), transl)
    start = fit_mano(hand, truth.joints, optimizer="adam", iterations=0, init_from_ik=False)
    fit = fit_mano(hand, truth.joints, optimizer="adam", iterations=400, lr=0.02, init_from_ik=False)
    assert fit.joint_error_mm < start.joint_error_mm / 5


def test_bad_targets_are_refused(open_hand):
    hand = HandModel(open_hand)
    with pytest.raises(FitInputError, match="shape"):
        fit_mano(hand, torch.zeros(5, 16, 3))
    bad = torch.zeros(5, 21, 3)
    bad[2, 3, 1] = float("nan")
    with pytest.raises(FitInputError, match="NaN"):
        fit_mano(hand, bad)
    with pytest.raises(ValueError, match="optimizer"):
        fit_mano(hand, torch.zeros(2, 21, 3), optimizer="sgd")
