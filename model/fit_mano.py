"""Fitting MANO (shape, per-frame pose and translation) to a sequence of 21 target joints.

Energy (the paper's hand fitting, distances in MILLIMETRES so that the weights compare with
a 1 mm^2 joint error; poses in radians):

    E = sum_t sum_j |J_tj(beta, theta_t, transl_t) - target_tj|^2
        + w_beta |beta|^2 + w_pose sum_t |theta_t|^2 + w_smooth sum_t |theta_{t+1} - theta_t|^2
        + w_accel sum_t sum_j |J_{t+1,j} - 2 J_tj + J_{t-1,j}|

with one beta per sequence and theta_t the 45-D articulation (flat_hand_mean convention:
0 is the flat hand); the global orientation is fitted but not regularized (its axis-angle
wraps at pi). Start values (:func:`initial_parameters`): rotations from analytic IK
(twist-free, the root from the palm), then the shape and translations in closed form for
those rotations (joints are linear in them), twice over; then L-BFGS. During the optimization only the 16 joints and the 5 fingertip vertices
are posed (:func:`posed_joints`); the full mesh is posed once at the end.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch

from pipeline.geometry.rotations import matrix_to_axis_angle
from pipeline.hand.ik import analytic_ik
from pipeline.hand.kinematic_tree import NUM_JOINTS
from pipeline.hand.joints import JointModel, posed_joints
from pipeline.hand.layer import HandModel

PALM_JOINTS = (1, 4, 7, 10)  # finger bases: moved by the root rotation only


class FitInputError(ValueError):
    """Target joints of the wrong shape or with non-finite values."""


@dataclass(frozen=True)
class FitWeights:
    """Regularizer weights of the fitting energy (see the module docstring for units)."""

    betas: float = 1e-2
    pose: float = 1e-2
    smooth: float = 1e-1
    accel: float = 1e-2


@dataclass
class FitResult:
    """betas (10,); global_orient (T,3), hand_pose (T,45) axis-angle (flat_hand_mean);
    transl (T,3) m; vertices (T,V,3) m; joints (T,21,3) m; joint_error_mm: mean joint
    distance to the targets; energy: the final energy."""

    betas: torch.Tensor
    global_orient: torch.Tensor
    hand_pose: torch.Tensor
    transl: torch.Tensor
    vertices: torch.Tensor
    joints: torch.Tensor
    joint_error_mm: float
    energy: float


def kabsch_rotation(source: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """Rotation R minimizing sum |R s_i - t_i|^2 over centred-at-origin point sets.
    source (P,3) or (B,P,3), target (B,P,3) -> (B,3,3), det +1."""
    source = source.expand_as(target)
    cov = target.transpose(-1, -2) @ source  # sum_i t_i s_i^T
    u, _, vh = torch.linalg.svd(cov)
    d = torch.sign(torch.linalg.det(u @ vh))
    fix = torch.diag_embed(torch.stack([torch.ones_like(d), torch.ones_like(d), d], -1))
    return u @ fix @ vh


def _ik_pose(template: torch.Tensor, target: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Twist-free rotations placing ``template`` (21,3) rest joints (relative to the wrist)
    on ``target`` (T,21,3): the root from the palm (Kabsch on the finger bases about the
    wrist), the fingers from analytic IK -> global_orient (T,3), hand_pose (T,45)."""
    rel = target - target[:, :1]
    root = kabsch_rotation(template[list(PALM_JOINTS)], rel[:, list(PALM_JOINTS)])
    pose = matrix_to_axis_angle(analytic_ik(rel, template, root_rotation=root).local_rotations)  # (T,16,3)
    return pose[:, 0], pose[:, 1:].reshape(target.shape[0], 45)


def _solve_shape(model: JointModel, target: torch.Tensor, full_pose: torch.Tensor,
                 beta_weight_m2: float) -> tuple[torch.Tensor, torch.Tensor]:
    """With the rotations fixed the joints are linear in (beta, transl): J = J0 + A beta +
    transl. Least squares over the sequence (one beta, transl per frame) with a ridge
    ``beta_weight_m2`` |beta|^2 (m^2 units). target (T,21,3), full_pose (T,48) -> betas
    (1,S), transl (T,3)."""
    frames, n_betas = target.shape[0], model.joint_shapedirs.shape[-1]
    # joints at beta = 0 and at each unit beta, in one batched call
    probes = torch.cat([target.new_zeros(1, n_betas), torch.eye(n_betas, dtype=target.dtype)])  # (S+1,S)
    joints = posed_joints(model, probes.repeat_interleave(frames, 0), full_pose.repeat(n_betas + 1, 1),
                          target.new_zeros((n_betas + 1) * frames, 3)).reshape(n_betas + 1, frames, -1, 3)
    base = joints[0]  # (T,21,3)
    basis = (joints[1:] - base).permute(1, 2, 3, 0)  # (T,21,3,S)
    # the best transl per frame is the mean residual over joints; remove it
    resid = (target - base) - (target - base).mean(1, keepdim=True)
    centred = basis - basis.mean(1, keepdim=True)
    a = centred.reshape(-1, n_betas)
    lhs = a.T @ a + beta_weight_m2 * torch.eye(n_betas, dtype=target.dtype)
    betas = torch.linalg.solve(lhs, a.T @ resid.reshape(-1))[None]
    transl = (target - base - (basis @ betas[0])).mean(1)
    return betas, transl


def initial_parameters(hand: HandModel, model: JointModel, target: torch.Tensor, rounds: int = 2,
                       beta_weight: float = FitWeights.betas) -> tuple[torch.Tensor, ...]:
    """Start values by alternating: IK rotations for the current shape's rest joints, then
    the shape and translations in closed form for those rotations (``rounds`` times, from
    the zero shape). target (T,21,3) m -> betas (1,S), global_orient (T,3), hand_pose (T,45),
    transl (T,3)."""
    n_betas = model.joint_shapedirs.shape[-1]
    betas = target.new_zeros(1, n_betas)
    for _ in range(rounds):
        rest = hand(target.new_zeros(1, 3), target.new_zeros(1, 45), betas).joints[0]
        orient, pose = _ik_pose(rest - rest[0], target)
        betas, transl = _solve_shape(model, target, torch.cat([orient, pose], -1), beta_weight * 1e-6)
    return betas, orient, pose, transl


def _energy(model: JointModel, target_mm: torch.Tensor, betas, orient, pose, transl, w: FitWeights) -> torch.Tensor:
    frames = target_mm.shape[0]
    joints = posed_joints(model, betas, torch.cat([orient, pose], -1), transl) * 1000.0
    energy = ((joints - target_mm) ** 2).sum()
    energy = energy + w.betas * (betas ** 2).sum() + w.pose * (pose ** 2).sum()
    if frames > 1:
        energy = energy + w.smooth * ((pose[1:] - pose[:-1]) ** 2).sum()
    if frames > 2:
        accel = joints[2:] - 2 * joints[1:-1] + joints[:-2]
        energy = energy + w.accel * ((accel ** 2).sum(-1) + 1e-12).sqrt().sum()
    return energy


def fit_mano(hand: HandModel, target_joints: torch.Tensor, weights: FitWeights = FitWeights(), *,
             optimizer: str = "lbfgs", iterations: int = 5, lr: float = 0.01,
             init_from_ik: bool = True) -> FitResult:
    """Fit one sequence. hand: a full-pose, flat_hand_mean :class:`HandModel`;
    target_joints (T,21,3) metres (any frame). ``optimizer`` "lbfgs" (``iterations`` outer
    steps of up to 10 inner iterations, strong-Wolfe line search) or "adam" (``iterations``
    steps at ``lr``). ``init_from_ik=False`` starts from the flat hand at the wrist."""
    if target_joints.dim() != 3 or target_joints.shape[1:] != (NUM_JOINTS, 3):
        raise FitInputError(f"target joints must have shape (T, 21, 3), got {tuple(target_joints.shape)}")
    if not torch.isfinite(target_joints).all():
        raise FitInputError("target joints contain NaN or infinite values")
    if optimizer not in ("lbfgs", "adam"):
        raise ValueError(f"optimizer must be 'lbfgs' or 'adam', got {optimizer!r}")
    dtype = hand.v_template.dtype
    target = target_joints.to(dtype=dtype, device=hand.v_template.device)
    frames = target.shape[0]
    joint_model = JointModel.from_hand(hand)
    with torch.no_grad():
        if init_from_ik:
            betas, orient, pose, transl = initial_parameters(hand, joint_model, target, beta_weight=weights.betas)
        else:
            rest_wrist = hand(target.new_zeros(1, 3), target.new_zeros(1, 45)).joints[0, 0]
            betas, orient, pose = target.new_zeros(1, hand.num_betas), target.new_zeros(frames, 3), target.new_zeros(frames, 45)
            transl = target[:, 0] - rest_wrist
    params = [betas.clone(), orient.clone(), pose.clone(), transl.clone()]
    for p in params:
        p.requires_grad_(True)
    target_mm = target * 1000.0

    def closure() -> torch.Tensor:
        opt.zero_grad(set_to_none=True)
        energy = _energy(joint_model, target_mm, *params, weights)
        energy.backward()
        return energy

    if optimizer == "lbfgs":
        opt = torch.optim.LBFGS(params, lr=1.0, max_iter=10, history_size=20, line_search_fn="strong_wolfe",
                                tolerance_grad=1e-9, tolerance_change=1e-12)
    else:
        opt = torch.optim.Adam(params, lr=lr)
    for _ in range(iterations):
        opt.step(closure)
    betas, orient, pose, transl = (p.detach() for p in params)
    with torch.no_grad():
        energy = float(_energy(joint_model, target_mm, betas, orient, pose, transl, weights))
        out = hand(orient, pose, betas.expand(frames, -1), transl)
    error = float((out.joints - target).norm(dim=-1).mean()) * 1000.0
    return FitResult(betas[0], orient, pose, transl, out.vertices, out.joints, error, energy)
