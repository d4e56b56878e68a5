"""Training losses of the two networks (the paper's L_init and L_disp).

All take joints (B,T,21,3) in metres, wrist frame; the wrist (joint 0) is fixed at 0 by
construction and left out. The paper's losses are the mean squared coordinate error over
the 20 non-wrist joints (m^2); :func:`joint_distance_loss` is the mean Euclidean joint
error instead (m, the MPJPE), a choice for the displacement network (``DISP_LOSSES``).
"""

from __future__ import annotations

import torch
import torch.nn.functional as F


def init_loss(pred_joints: torch.Tensor, gt_joints: torch.Tensor) -> torch.Tensor:
    """L_init = MSE(j_init, j_gt) over joints 1..20 -> scalar (m^2)."""
    return F.mse_loss(pred_joints[..., 1:, :], gt_joints[..., 1:, :])


def joint_distance_loss(pred_joints: torch.Tensor, gt_joints: torch.Tensor) -> torch.Tensor:
    """Mean Euclidean distance ||j - j_gt|| over joints 1..20 and every frame -> scalar (m):
    the MPJPE of the 20 joints. (A 1e-12 m^2 floor under the square root keeps the gradient
    finite at zero error.)"""
    diff = pred_joints[..., 1:, :] - gt_joints[..., 1:, :]
    return (diff.pow(2).sum(-1) + 1e-12).sqrt().mean()


DISP_LOSSES = {"mse": init_loss, "distance": joint_distance_loss}


def disp_loss(init_joints: torch.Tensor, displacement: torch.Tensor, gt_joints: torch.Tensor,
              kind: str = "mse") -> torch.Tensor:
    """L_disp on j_init.detach() + d over joints 1..20 -> scalar; no gradient reaches the
    initializer through this term. kind "mse": the paper's squared error (m^2);
    "distance": :func:`joint_distance_loss` (m)."""
    if kind not in DISP_LOSSES:
        raise ValueError(f"unknown displacement loss {kind!r}; known: {', '.join(DISP_LOSSES)}")
    return DISP_LOSSES[kind](init_joints.detach() + displacement, gt_joints)


def gears_loss(init_joints: torch.Tensor, displacement: torch.Tensor, gt_joints: torch.Tensor,
               init_weight: float = 0.5, disp_weight: float = 0.5) -> torch.Tensor:
    """The published joint objective: 0.5 L_init + 0.5 L_disp -> scalar (m^2)."""
    return init_weight * init_loss(init_joints, gt_joints) + disp_weight * disp_loss(init_joints, displacement, gt_joints)


def init_batch_loss(model, batch: dict) -> torch.Tensor:
    """L_init of a JointInitNet on a batch with ``traj``, ``cube``, ``cube_valid``, ``joints``."""
    return init_loss(model(batch["traj"], batch["cube"], batch["cube_valid"]), batch["joints"])


def disp_batch_loss(model, batch: dict, kind: str = "mse") -> torch.Tensor:
    """L_disp (``kind``: see :func:`disp_loss`) of a JointDisplacementNet on a batch with
    ``init_joints``, ``sphere``, ``sphere_mask``, ``joints``."""
    out = model(batch["init_joints"], batch["sphere"], batch["sphere_mask"])
    return disp_loss(batch["init_joints"], out.displacement, batch["joints"], kind)
