"""MANO fitting: the reduced joint model, the start values, recovery of known parameters and the
penetration term."""

from __future__ import annotations

import numpy as np
import pytest
import torch
import trimesh

from model.fit_mano import FitInputError, FitWeights, JointModel, ObjectTrack, VertexSubset, fit_mano, posed_joints
from pipeline.hand.layer import HandModel
from tests.penetration_cases import cutting_box, max_depth_mm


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


def test_a_vertex_subset_is_posed_like_the_hand_model(open_hand):
    hand = HandModel(open_hand, dtype=torch.float64)
    betas, orient, pose, transl = _sequence(5, seed=2, dtype=torch.float64)
    ids = torch.tensor([0, 17, 400, 1203, hand.v_template.shape[0] - 1])
    expected = hand(orient, pose, betas.expand(5, -1), transl).vertices[:, ids]
    got = VertexSubset.of(hand, ids).posed(JointModel.from_hand(hand), betas, torch.cat([orient, pose], -1), transl)
    assert torch.allclose(got, expected, atol=1e-12)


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


def test_the_penetration_term_pushes_the_hand_out_of_the_object(open_hand):
    hand = HandModel(open_hand)
    betas, orient, pose, transl = _sequence(frames=12, seed=3)
    truth = hand(orient, pose, betas.expand(12, -1), transl)
    mesh, rot, trans = cutting_box(truth.vertices, depth=0.005)
    track = ObjectTrack.from_mesh(mesh, rot, trans)
    plain = fit_mano(hand, truth.joints)
    assert max_depth_mm(mesh, rot, trans, plain.vertices) > 4.0  # the joint fit stays inside
    # a quadratic penalty against the joint term: the depth falls with the weight
    depths, errors = [], []
    for weight in (10.0, 100.0):
        pushed = fit_mano(hand, truth.joints, FitWeights(penetration=weight), obj=track)
        depths.append(max_depth_mm(mesh, rot, trans, pushed.vertices))
        errors.append(pushed.joint_error_mm)
    assert depths[0] < 2.5 and depths[1] < 1.0, depths
    # at the cost of a joint error of a few mm: a whole side of the hand was 5 mm inside
    assert plain.joint_error_mm < 0.5 and max(errors) < 4.0, (plain.joint_error_mm, errors)


def test_without_weight_or_contact_the_object_changes_nothing(open_hand):
    hand = HandModel(open_hand)
    betas, orient, pose, transl = _sequence(frames=6, seed=4)
    truth = hand(orient, pose, betas.expand(6, -1), transl)
    plain = fit_mano(hand, truth.joints)
    mesh, rot, trans = cutting_box(truth.vertices, depth=0.005)
    unweighted = fit_mano(hand, truth.joints, obj=ObjectTrack.from_mesh(mesh, rot, trans))
    far = fit_mano(hand, truth.joints, FitWeights(penetration=10.0),
                   obj=ObjectTrack.from_mesh(mesh, rot, trans + np.array([0.0, 0.0, 5.0])))
    for other in (unweighted, far):
        assert torch.equal(other.vertices, plain.vertices)


def test_object_poses_of_the_wrong_length_and_negative_weights_are_refused(open_hand):
    hand = HandModel(open_hand)
    track = ObjectTrack.from_mesh(trimesh.creation.box((0.1, 0.1, 0.1)), np.tile(np.eye(3), (4, 1, 1)), np.zeros((4, 3)))
    with pytest.raises(FitInputError, match="object poses"):
        fit_mano(hand, torch.zeros(5, 21, 3), FitWeights(penetration=1.0), obj=track)
    with pytest.raises(ValueError, match="penetration weight"):
        fit_mano(hand, torch.zeros(4, 21, 3), FitWeights(penetration=-1.0), obj=track)
