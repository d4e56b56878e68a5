"""L_init, L_disp, the published 0.5/0.5 combination and the surface-distance term on known tensors."""

from __future__ import annotations

import pytest
import torch

from model.disp_net import DisplacementOutput
from model.losses import (SURFACE_NEAR, disp_batch_loss, disp_loss, gears_loss, init_loss, joint_distance_loss,
                          sensed_signed_distance, surface_distance_loss)
from pipeline.geometry.rotations import axis_angle_to_matrix


def _gt():
    gt = torch.zeros(1, 2, 21, 3)
    gt[..., 1:, :] = 0.1
    return gt


def test_init_loss_known_value_ignores_wrist():
    gt = _gt()
    pred = gt.clone()
    pred[..., 0, :] = 5.0  # the wrist is not scored
    pred[0, 0, 7, 2] += 0.2  # one coordinate off by 0.2 among 2*20*3 = 120
    assert torch.allclose(init_loss(pred, gt), torch.tensor(0.04 / 120))


def test_disp_loss_known_value_and_no_gradient_to_init():
    gt = _gt()
    init = (gt + 0.01).requires_grad_(True)
    disp = torch.full_like(gt, -0.01)
    disp[..., 0, :] = 0
    disp[0, 1, 3, 0] += 0.3
    disp.requires_grad_(True)
    loss = disp_loss(init, disp, gt)
    assert torch.allclose(loss, torch.tensor(0.09 / 120))
    loss.backward()
    assert init.grad is None
    assert disp.grad[0, 1, 3, 0] > 0


def test_gears_loss_is_the_half_half_sum():
    gt = _gt()
    init = gt + 0.02  # every scored coordinate off by 0.02
    disp = torch.full_like(gt, -0.01)  # halves it
    expected = 0.5 * 0.02**2 + 0.5 * 0.01**2
    assert torch.allclose(gears_loss(init, disp, gt), torch.tensor(expected))


def test_joint_distance_loss_known_value():
    """One joint of 2 x 20 scored off by (0.03, 0.04, 0) -> 0.05 m; the wrist is not scored."""
    gt = _gt()
    pred = gt.clone()
    pred[..., 0, :] = 5.0
    pred[0, 1, 4, :2] += torch.tensor([0.03, 0.04])
    assert torch.allclose(joint_distance_loss(pred, gt), torch.tensor(0.05 / 40), atol=2e-6)  # the 1e-6 m floor of zero-error joints
    disp = torch.zeros_like(gt).requires_grad_(True)
    loss = disp_loss(pred, disp, gt, kind="distance")
    assert torch.allclose(loss, torch.tensor(0.05 / 40), atol=2e-6)  # the 1e-6 m floor of zero-error joints
    loss.backward()
    assert torch.isfinite(disp.grad).all()  # zero-error joints included
    assert torch.allclose(disp.grad[0, 1, 4], torch.tensor([0.6, 0.8, 0.0]) / 40, atol=1e-6)


def test_disp_loss_unknown_kind():
    gt = _gt()
    with pytest.raises(ValueError, match="unknown displacement loss"):
        disp_loss(gt, torch.zeros_like(gt), gt, kind="l3")


def _plane_sensor(batch=(2, 3), k=16, seed=0):
    """Every joint's sphere saw the plane z = 0 of its own frame (normals +z); the last
    four of its K points are masked out and lie off the plane (must be ignored)."""
    g = torch.Generator().manual_seed(seed)
    pts = torch.rand(*batch, 21, k, 3, generator=g, dtype=torch.float64) * 0.04 - 0.02
    pts[..., 2] = 0.0
    pts[..., -4:, 2] = 0.003
    nrm = torch.zeros_like(pts)
    nrm[..., 2] = 1.0
    mask = torch.ones(*batch, 21, k, dtype=torch.bool)
    mask[..., -4:] = False
    return torch.cat([pts, nrm], -1), mask


def test_sensed_signed_distance_of_a_plane():
    sphere, mask = _plane_sensor()
    x = torch.zeros(2, 3, 21, 3, dtype=torch.float64)
    x[..., 2] = torch.linspace(-0.01, 0.01, 21, dtype=torch.float64)
    d, gap = sensed_signed_distance(x, sphere, mask)
    assert torch.allclose(d, x[..., 2], atol=1e-12)  # the height above the plane, sign included
    assert (gap >= x[..., 2].abs() - 1e-12).all()
    d, gap = sensed_signed_distance(x, sphere, torch.zeros_like(mask))
    assert torch.isinf(gap).all()


def test_surface_distance_loss_is_the_height_error_in_the_joint_frames():
    sphere, mask = _plane_sensor()
    rot = axis_angle_to_matrix(torch.randn(2, 3, 21, 3, generator=torch.Generator().manual_seed(1), dtype=torch.float64))
    init = torch.randn(2, 3, 21, 3, dtype=torch.float64) * 0.05
    # in each joint's frame: the truth 7 mm above the plane, the prediction 4 mm, moved sideways
    truth_local = torch.tensor([0.001, -0.002, 0.007], dtype=torch.float64).expand(2, 3, 21, 3)
    pred_local = torch.tensor([-0.003, 0.002, 0.004], dtype=torch.float64).expand(2, 3, 21, 3)
    gt = init + torch.einsum("...ij,...j->...i", rot, truth_local)
    disp = torch.einsum("...ij,...j->...i", rot, pred_local).clone().requires_grad_(True)
    loss = surface_distance_loss(disp, rot, init, gt, sphere, mask)
    assert torch.isclose(loss, torch.tensor(0.003, dtype=torch.float64), atol=1e-12)
    loss.backward()
    # the gradient moves the prediction along the plane's normal (G_k e_z) only
    normal = rot[..., :, 2]
    assert torch.allclose(disp.grad[..., 1:, :], -normal[..., 1:, :] / (2 * 3 * 20), atol=1e-12)
    assert torch.all(disp.grad[..., 0, :] == 0)  # the wrist is left out
    # a truth farther than SURFACE_NEAR from every sensed point counts for nothing
    far = init + torch.einsum("...ij,...j->...i", rot, torch.tensor([0.0, 0.0, SURFACE_NEAR + 0.001],
                                                                  dtype=torch.float64).expand(2, 3, 21, 3))
    assert surface_distance_loss(disp, rot, init, far, sphere, mask) == 0.0


def test_the_surface_term_adds_to_the_displacement_loss():
    sphere, mask = _plane_sensor(batch=(1, 4))
    init = torch.zeros(1, 4, 21, 3)
    init[..., 1:, 0] = torch.linspace(0.02, 0.1, 20)
    gt = init.clone()
    gt[..., 1:, 2] += 0.006
    batch = {"init_joints": init, "sphere": sphere.float(), "sphere_mask": mask, "joints": gt}

    class Frozen(torch.nn.Module):  # zero displacement, identity joint frames
        def forward(self, init_joints, sphere, sphere_mask):
            eye = torch.eye(3).expand(*init_joints.shape[:3], 3, 3)
            return DisplacementOutput(init_joints, torch.zeros_like(init_joints), eye)

    plain = disp_batch_loss(Frozen(), batch, "distance")
    assert torch.isclose(plain, torch.tensor(0.006))
    assert torch.isclose(disp_batch_loss(Frozen(), batch, "distance", surface_weight=0.5), torch.tensor(0.009))
