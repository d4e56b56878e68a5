"""The hand from a correspondence field: the hand pose fitted with the wrist kept at the given
trajectory (TOCH's last step, adapted: rotation and translation are inputs).

Per correspondence m: a frame, a face of the rest-pose template (vertex ids, barycentric
weights) and a world target. The posed hand's barycentric point should reach the target:
minimize mean_m |x_m(theta) - target_m|^2 + w_smooth mean_t |theta_t+1 - theta_t|^2
+ w_prior mean_t |theta_t - theta_0|^2 over the 45-D axis-angle pose theta (T,45), by Adam,
all frames at once. The wrist: global orientation = the given rotation, translation putting
joint 0 at the given position. The shape: given (the training subjects' mean), or one per
segment fitted too (TOCH's one beta per sequence). Pose correctives (posedirs) are left out of the fit (they move
the surface by millimetres and do not move the joints). Metres.
"""

from __future__ import annotations

import numpy as np
import torch

from pipeline.geometry.rotations import axis_angle_to_matrix
from pipeline.hand.kinematic_tree import PARENTS_16
from pipeline.hand.layer import HandModel


def _levels() -> list[list[int]]:
    """The 15 finger joints of PARENTS_16 grouped by depth (each group's parents come before)."""
    depth = [0] * 16
    for j in range(1, 16):
        depth[j] = depth[PARENTS_16[j]] + 1
    return [[j for j in range(16) if depth[j] == d] for d in range(1, max(depth) + 1)]


def shaped_template(hand: HandModel, betas: torch.Tensor | None) -> torch.Tensor:
    """The rest-pose vertices (V,3) of shape betas (S,) (None: the model's template)."""
    if betas is None:
        return hand.v_template
    return hand.v_template + torch.einsum("vcs,s->vc", hand.shapedirs[..., :len(betas)], betas)


def _skinning_transforms(hand: HandModel, wrist_rot: torch.Tensor, pose: torch.Tensor, v_shaped: torch.Tensor
                         ) -> tuple[torch.Tensor, torch.Tensor]:
    """Per joint the skinning map of the hand with rest vertices v_shaped (V,3), root at its
    rest position: rotation (T,16,3,3) and translation (T,16,3) taking a rest-pose point to its
    posed position; and the rest joints (16,3). Forward kinematics one tree level at a time."""
    rest = hand.j_regressor @ v_shaped
    n = len(pose)
    local = axis_angle_to_matrix(pose.reshape(n, 15, 3))
    rot = [None] * 16
    pos = [None] * 16
    rot[0], pos[0] = wrist_rot, rest[0].expand(n, 3)
    for level in _levels():
        parents = [PARENTS_16[j] for j in level]
        r_par = torch.stack([rot[q] for q in parents], 1)                     # (T,L,3,3)
        p_par = torch.stack([pos[q] for q in parents], 1)
        r = r_par @ local[:, [j - 1 for j in level]]
        p = p_par + (r_par @ (rest[level] - rest[parents])[None, :, :, None])[..., 0]
        for k, j in enumerate(level):
            rot[j], pos[j] = r[:, k], p[:, k]
    rot, pos = torch.stack(rot, 1), torch.stack(pos, 1)
    return rot, pos - (rot @ rest[None, :, :, None])[..., 0], rest


def skinned_basis(hand: HandModel, vids: torch.Tensor, bary: torch.Tensor, v_shaped: torch.Tensor
                  ) -> tuple[torch.Tensor, torch.Tensor]:
    """Constants of a barycentric surface point under skinning: a (...,16) = sum_k b_k w_kj and
    u (...,16,3) = sum_k b_k w_kj v_k, so that its posed position is sum_j R_j u_j + a_j t_j
    (vids (...,3) face vertex ids, bary (...,3) weights; rest vertices v_shaped (V,3), no
    pose correctives)."""
    w = hand.weights[vids] * bary[..., None]                                  # (...,3,16)
    return w.sum(-2), torch.einsum("...kj,...kc->...jc", w, v_shaped[vids])


def posed_points(hand: HandModel, wrist_rot: torch.Tensor, wrist_pos: torch.Tensor, pose: torch.Tensor,
                 a: torch.Tensor, u: torch.Tensor, v_shaped: torch.Tensor) -> torch.Tensor:
    """The posed hand's barycentric points (T,K,3), world metres: wrist_rot (T,3,3), wrist_pos
    (T,3) (joint 0), pose (T,45) axis-angle; a (T,K,16), u (T,K,16,3) from
    :func:`skinned_basis` with the same v_shaped (V,3) (K points per frame; padding with
    a = u = 0 lands on the translation)."""
    rot, trans, rest = _skinning_transforms(hand, wrist_rot, pose, v_shaped)
    x = torch.einsum("tjab,tkjb->tka", rot, u) + torch.einsum("tkj,tja->tka", a, trans)
    return x + (wrist_pos - rest[0])[:, None]


def fit_pose(hand: HandModel, wrist_rot: np.ndarray, wrist_pos: np.ndarray, frame: np.ndarray, vids: np.ndarray,
             bary: np.ndarray, target: np.ndarray, init_pose: np.ndarray, steps: int = 150, lr: float = 0.05,
             w_smooth: float = 1e-3, w_prior: float = 1e-5, basis: np.ndarray | None = None,
             betas: np.ndarray | None = None, fit_betas: bool = False, w_betas: float = 1e-3
             ) -> tuple[np.ndarray, np.ndarray | None]:
    """The pose (T,45) axis-angle fitting the correspondences (module docstring): wrist_rot
    (T,3,3), wrist_pos (T,3); frame (M,) non-decreasing, vids (M,3), bary (M,3), target (M,3)
    metres; init_pose (45,) the start and the prior's centre (frames without correspondences
    keep it or follow their neighbours through the smoothness term); basis (C,45): fit
    init + coefficients (T,C) @ basis instead (e.g. the model's PCA components), the
    smoothness and prior then on the coefficients. betas (S,): the hand's shape (None: the
    template); fit_betas: one shape for the segment fitted too, with prior
    w_betas |beta - betas|^2. Returns (pose (T,45), betas (S,) or None)."""
    n = len(wrist_rot)
    dtype = hand.v_template.dtype
    init = torch.as_tensor(np.broadcast_to(init_pose, (n, 45)).copy(), dtype=dtype)
    beta0 = None if betas is None else torch.as_tensor(np.asarray(betas), dtype=dtype)
    if len(frame) == 0 or steps <= 0:
        return init.numpy().astype(np.float64), None if betas is None else np.asarray(betas, np.float64)
    frame = np.asarray(frame, np.int64)
    order = np.argsort(frame, kind="stable")
    frame = frame[order]
    counts = np.bincount(frame, minlength=n)
    slot = np.arange(len(frame)) - np.repeat(np.cumsum(counts) - counts, counts)   # index within its frame
    k = int(counts.max())
    as_t = lambda x, d=dtype: torch.as_tensor(np.ascontiguousarray(x), dtype=d)
    vid = torch.zeros(n, k, 3, dtype=torch.long)
    bar = torch.zeros(n, k, 3, dtype=dtype)
    tgt = torch.zeros(n, k, 3, dtype=dtype)
    weight = torch.zeros(n, k, dtype=dtype)
    fr, sl = torch.as_tensor(frame), torch.as_tensor(slot)
    vid[fr, sl] = as_t(np.asarray(vids)[order], torch.long)
    bar[fr, sl], tgt[fr, sl], weight[fr, sl] = as_t(np.asarray(bary)[order]), as_t(np.asarray(target)[order]), 1.0
    weight = weight / weight.sum()
    beta = None if beta0 is None else beta0.clone().requires_grad_(fit_betas)
    if not fit_betas:
        with torch.no_grad():
            v_fixed = shaped_template(hand, beta)
            a_fixed, u_fixed = skinned_basis(hand, vid, bar, v_fixed)
    rot, pos = as_t(wrist_rot), as_t(wrist_pos)
    if basis is None:
        var = init.clone().requires_grad_(True)
        to_pose = lambda v: v
    else:
        b = as_t(basis)
        var = torch.zeros(n, len(b), dtype=dtype, requires_grad=True)
        to_pose = lambda v: init + v @ b
    opt = torch.optim.Adam([var] + ([beta] if fit_betas else []), lr=lr)
    for _ in range(steps):
        opt.zero_grad(set_to_none=True)
        pose = to_pose(var)
        if fit_betas:
            v_shaped = shaped_template(hand, beta)
            a, u = skinned_basis(hand, vid, bar, v_shaped)
        else:
            v_shaped, a, u = v_fixed, a_fixed, u_fixed
        err = (((posed_points(hand, rot, pos, pose, a, u, v_shaped) - tgt) ** 2).sum(-1) * weight).sum()
        reg = var if basis is not None else var - init
        smooth = ((var[1:] - var[:-1]) ** 2).sum(-1).mean() if n > 1 else var.new_zeros(())
        prior = (reg ** 2).sum(-1).mean()
        loss = err + w_smooth * smooth + w_prior * prior
        if fit_betas:
            loss = loss + w_betas * ((beta - beta0) ** 2).sum()
        loss.backward()
        opt.step()
    with torch.no_grad():
        pose = to_pose(var).numpy().astype(np.float64)
        return pose, None if beta is None else beta.detach().numpy().astype(np.float64)


def hand_joints(hand: HandModel, wrist_rot: np.ndarray, wrist_pos: np.ndarray, pose: np.ndarray,
                betas: np.ndarray | None = None) -> np.ndarray:
    """World joints (T,21,3) of the hand of shape betas (S,) (None: the template) posed by pose
    (T,45) with global orientation wrist_rot (T,3,3) and joint 0 at wrist_pos (T,3)."""
    from pipeline.geometry.rotations import matrix_to_axis_angle
    dtype = hand.v_template.dtype
    n = len(pose)
    with torch.no_grad():
        b = None if betas is None else torch.as_tensor(np.asarray(betas), dtype=dtype)
        go = torch.as_tensor(matrix_to_axis_angle(np.asarray(wrist_rot, np.float64)), dtype=dtype)
        rest0 = hand.j_regressor[0] @ shaped_template(hand, b)
        transl = torch.as_tensor(np.asarray(wrist_pos), dtype=dtype) - rest0
        out = hand(go, torch.as_tensor(pose, dtype=dtype), None if b is None else b.expand(n, len(b)), transl)
    return out.joints.numpy().astype(np.float64)

