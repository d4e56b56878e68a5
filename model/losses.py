"""Training losses of the two networks (the paper's L_init and L_disp).

All take joints (B,T,21,3) in metres, wrist frame; the wrist (joint 0) is fixed at 0 by
construction and left out. The paper's losses are the mean squared coordinate error over
the 20 non-wrist joints (m^2); :func:`joint_distance_loss` is the mean Euclidean joint
error instead (m, the MPJPE), a choice for the displacement network (``DISP_LOSSES``).
:func:`surface_distance_loss` (not in the paper) adds the error of the joints' distance to
the surface the sphere sensor saw, for the joints near it.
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
SURFACE_NEAR = 0.015  # m: a joint whose ground truth lies this near a sensed point is "near the surface"


def sensed_signed_distance(points: torch.Tensor, sphere: torch.Tensor, sphere_mask: torch.Tensor
                           ) -> tuple[torch.Tensor, torch.Tensor]:
    """Signed distance of one point per joint to the surface its sphere sensor saw: the
    point's offset from the nearest sensed point q along q's normal, (x - q) . n_q.
    points (...,3), sphere (...,K,6) points + normals, sphere_mask (...,K), all in the
    joint's frame, m -> (signed distance (...), |x - q| (...); inf where nothing was
    sensed). Differentiable in ``points`` (the choice of q is not)."""
    pts, nrm = sphere[..., :3], sphere[..., 3:]
    gap = (pts - points[..., None, :]).norm(dim=-1).masked_fill(~sphere_mask, float("inf"))
    nearest = gap.detach().argmin(-1, keepdim=True)
    pick = nearest[..., None].expand(*nearest.shape, 3)
    q, n = pts.gather(-2, pick)[..., 0, :], nrm.gather(-2, pick)[..., 0, :]
    return ((points - q) * n).sum(-1), gap.gather(-1, nearest)[..., 0]


def surface_distance_loss(displacement: torch.Tensor, global_rotations: torch.Tensor, init_joints: torch.Tensor,
                          gt_joints: torch.Tensor, sphere: torch.Tensor, sphere_mask: torch.Tensor,
                          near: float = SURFACE_NEAR) -> torch.Tensor:
    """Mean |s(j_init + d) - s(j_gt)| (m) over the non-wrist joints whose ground truth lies
    within ``near`` of a sensed point, s the :func:`sensed_signed_distance` in the joint's
    frame T_k (offsets from the initialized joint rotated by G_k^T); 0 when no joint is
    near. displacement, init/gt joints (B,T,21,3) wrist frame; global_rotations
    (B,T,21,3,3) the G_k the sphere was expressed with; sphere (B,T,21,K,6), mask (B,T,21,K)."""
    pred = torch.einsum("...ji,...j->...i", global_rotations, displacement)
    truth = torch.einsum("...ji,...j->...i", global_rotations, gt_joints - init_joints.detach())
    s_pred, _ = sensed_signed_distance(pred, sphere, sphere_mask)
    s_true, gap = sensed_signed_distance(truth, sphere, sphere_mask)
    chosen = gap < near
    chosen[..., 0] = False
    if not chosen.any():
        return displacement.sum() * 0.0
    return (s_pred - s_true)[chosen].abs().mean()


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
    """L_init of a JointInitNet on a batch with ``traj``, ``cube``, ``cube_valid``, ``joints``
    (and ``betas`` (B,S), the subjects' shapes, when the dataset gives them)."""
    return init_loss(model(batch["traj"], batch["cube"], batch["cube_valid"], batch.get("betas")), batch["joints"])


def disp_batch_loss(model, batch: dict, kind: str = "mse", surface_weight: float = 0.0) -> torch.Tensor:
    """L_disp (``kind``: see :func:`disp_loss`) of a JointDisplacementNet on a batch with
    ``init_joints``, ``sphere``, ``sphere_mask``, ``joints``, plus ``surface_weight`` times
    :func:`surface_distance_loss`."""
    out = model(batch["init_joints"], batch["sphere"], batch["sphere_mask"])
    loss = disp_loss(batch["init_joints"], out.displacement, batch["joints"], kind)
    if surface_weight:
        loss = loss + surface_weight * surface_distance_loss(out.displacement, out.global_rotations,
                                                             batch["init_joints"], batch["joints"],
                                                             batch["sphere"], batch["sphere_mask"])
    return loss
