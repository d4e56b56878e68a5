"""L_init, L_disp and the published 0.5/0.5 combination on known tensors."""

from __future__ import annotations

import pytest
import torch

from model.losses import disp_loss, gears_loss, init_loss, joint_distance_loss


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
