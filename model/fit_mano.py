"""Fitting MANO (shape, per-frame pose and translation) to a sequence of 21 target joints.

Energy (the paper's hand fitting, distances in MILLIMETRES so that the weights compare with
a 1 mm^2 joint error; poses in radians):

    E = sum_t sum_j |J_tj(beta, theta_t, transl_t) - target_tj|^2
        + w_beta |beta|^2 + w_pose sum_t |theta_t|^2 + w_smooth sum_t |theta_{t+1} - theta_t|^2
        + w_accel sum_t sum_j |J_{t+1,j} - 2 J_tj + J_{t-1,j}|

and, when the object is given (:class:`ObjectTrack`) and ``w_pen`` > 0, a penetration term
over the hand's vertices v (their signed distance d_tv to the object, mm, negative inside):

    + w_pen sum_t sum_v min(d_tv, 0)^2

with one beta per sequence and theta_t the 45-D articulation (flat_hand_mean convention:
0 is the flat hand); the global orientation is fitted but not regularized (its axis-angle
wraps at pi). Start values (:func:`initial_parameters`): rotations from analytic IK
(twist-free, the root from the palm), then the shape and translations in closed form for
those rotations (joints are linear in them), twice over; then L-BFGS on the joint energy.
During the optimization only the 16 joints and the 5 fingertip vertices are posed
(:func:`posed_joints`); the full mesh is posed once at the end.

The penetration term (not in the paper, whose fit sees the joints only: a hand fitted to
joints a few millimetres off puts fingers inside the object) then runs ``penetration_steps``
more L-BFGS steps on the whole energy. The object's signed distance is sampled once on a
2 mm lattice over the part of the object the hand can reach (:class:`DistanceGrid`), and
each step poses only the vertices that came within 1 cm of the object in some frame.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Callable

import numpy as np
import torch
import torch._dynamo  # noqa: F401  (see below)
import trimesh

from pipeline.errors import UserError
from pipeline.geometry.distance_grid import DistanceGrid
from pipeline.geometry.kabsch import kabsch_rotation
from pipeline.geometry.object_field import ObjectField
from pipeline.geometry.object_frame import to_object_frame
from pipeline.geometry.rotations import axis_angle_to_matrix, matrix_to_axis_angle
from pipeline.hand.ik import analytic_ik
from pipeline.hand.joints import JointModel, posed_joints
from pipeline.hand.kinematic_tree import NUM_JOINTS, PARENTS_16
from pipeline.hand.layer import HandModel
from pipeline.hand.lbs import blend_shapes, forward_kinematics, pose_offsets, skin

# torch's optimizers import torch._dynamo when the first one is built (1.5 s with its bytecode,
# 5 s without). Imported with this module, it is compiled by the set-up (gears.bytecode) and
# loaded once by a stage's fork server, whose pool workers (fits, scoring, the baselines' runs:
# their job modules import this one) inherit it instead of paying it each
# (docs/experiments.md, 12-22 "The real-motion stages' time").
PALM_JOINTS = (1, 4, 7, 10)  # finger bases: moved by the root rotation only
GRID_PITCH = 0.002  # m: lattice of the object's signed distance for the penetration term
REACH = 0.01        # m: vertices nearer the object than this in some frame enter the term


class FitInputError(UserError, ValueError):
    """Target joints of the wrong shape or with non-finite values."""


@dataclass(frozen=True)
class FitWeights:
    """Regularizer weights of the fitting energy (see the module docstring for units)."""

    betas: float = 1e-2
    pose: float = 1e-2
    smooth: float = 1e-1
    accel: float = 1e-2
    penetration: float = 0.0


@dataclass(frozen=True)
class ObjectTrack:
    """The object a hand sequence interacts with, for the penetration term: its distance
    function and box in its own frame plus its pose in every frame of the fit (the mesh
    queries themselves are :class:`ObjectField`'s).

    signed_distance: (N,3) points in the object's frame -> (N,) metres, negative inside;
    bounds (2,3) m: the object's box in that frame; rotations (T,3,3), translations (T,3):
    the object's pose per frame (world point = R_t p + t_t), in the fit's world."""

    signed_distance: Callable[[np.ndarray], np.ndarray]
    bounds: np.ndarray
    rotations: np.ndarray
    translations: np.ndarray

    @classmethod
    def from_mesh(cls, mesh: trimesh.Trimesh, rotations: np.ndarray, translations: np.ndarray) -> "ObjectTrack":
        """The track of ``mesh`` (its own frame, metres; exact distances from open3d)."""
        return cls(ObjectField(mesh).signed_distance, np.asarray(mesh.bounds, np.float64),
                   np.asarray(rotations, np.float64), np.asarray(translations, np.float64))


@dataclass(frozen=True)
class _Penetration:
    """The penetration term of some L-BFGS steps: the object's distance grid (its frame),
    its poses (T,3,3), (T,3) as tensors, and the weight."""

    grid: DistanceGrid
    rotations: torch.Tensor
    translations: torch.Tensor
    weight: float
    vertices: VertexSubset

    def energy(self, model: JointModel, betas: torch.Tensor, full_pose: torch.Tensor,
               transl: torch.Tensor) -> torch.Tensor:
        """w sum min(d, 0)^2 over the subset's posed vertices, d in mm."""
        points = self.vertices.posed(model, betas, full_pose, transl)
        depth = (self.grid(to_object_frame(points, self.rotations, self.translations)) * 1000.0).clamp(max=0.0)
        return self.weight * (depth ** 2).sum()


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


def template_betas(hand: HandModel, template) -> np.ndarray:
    """The shape (S,) whose blend shapes turn the hand's template into ``template`` (V*3 or
    (V,3), m; GRAB's ``vtemp``), by least squares; exact for a template made by the model's own
    shape space (a subject of the synthetic data, a fitted real take)."""
    dirs = hand.shapedirs.double().cpu().numpy().reshape(-1, hand.shapedirs.shape[-1])
    offset = np.asarray(template, np.float64).reshape(-1) - hand.v_template.double().cpu().numpy().reshape(-1)
    return np.linalg.lstsq(dirs, offset, rcond=None)[0]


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
    probes = torch.cat([target.new_zeros(1, n_betas), torch.eye(n_betas, dtype=target.dtype, device=target.device)])
    joints = posed_joints(model, probes.repeat_interleave(frames, 0), full_pose.repeat(n_betas + 1, 1),
                          target.new_zeros((n_betas + 1) * frames, 3)).reshape(n_betas + 1, frames, -1, 3)
    base = joints[0]  # (T,21,3)
    basis = (joints[1:] - base).permute(1, 2, 3, 0)  # (T,21,3,S)
    # the best transl per frame is the mean residual over joints; remove it
    resid = (target - base) - (target - base).mean(1, keepdim=True)
    centred = basis - basis.mean(1, keepdim=True)
    a = centred.reshape(-1, n_betas)
    lhs = a.T @ a + beta_weight_m2 * torch.eye(n_betas, dtype=target.dtype, device=target.device)
    betas = torch.linalg.solve(lhs, a.T @ resid.reshape(-1))[None]
    transl = (target - base - (basis @ betas[0])).mean(1)
    return betas, transl


def initial_parameters(hand: HandModel, model: JointModel, target: torch.Tensor, rounds: int = 2,
                       beta_weight: float = FitWeights.betas, betas: torch.Tensor | None = None
                       ) -> tuple[torch.Tensor, ...]:
    """Start values by alternating: IK rotations for the current shape's rest joints, then
    the shape and translations in closed form for those rotations (``rounds`` times, from
    the zero shape). With ``betas`` (S,) given, the shape is that one: one round of IK for its
    rest joints and the translations in closed form (the mean joint residual). target (T,21,3)
    m -> betas (1,S), global_orient (T,3), hand_pose (T,45), transl (T,3)."""
    n_betas = model.joint_shapedirs.shape[-1]
    if betas is not None:
        shape = betas.to(target).reshape(1, -1)
        rest = hand(target.new_zeros(1, 3), target.new_zeros(1, 45), shape).joints[0]
        orient, pose = _ik_pose(rest - rest[0], target)
        posed = posed_joints(model, shape, torch.cat([orient, pose], -1), target.new_zeros(target.shape[0], 3))
        return shape, orient, pose, (target - posed).mean(1)
    shape = target.new_zeros(1, n_betas)
    for _ in range(rounds):
        rest = hand(target.new_zeros(1, 3), target.new_zeros(1, 45), shape).joints[0]
        orient, pose = _ik_pose(rest - rest[0], target)
        shape, transl = _solve_shape(model, target, torch.cat([orient, pose], -1), beta_weight * 1e-6)
    return shape, orient, pose, transl


def _energy(model: JointModel, target_mm: torch.Tensor, betas, orient, pose, transl, w: FitWeights,
            penetration: _Penetration | None = None) -> torch.Tensor:
    """The fitting energy (module docstring), the penetration term with ``penetration``."""
    frames = target_mm.shape[0]
    full_pose = torch.cat([orient, pose], -1)
    joints = posed_joints(model, betas, full_pose, transl) * 1000.0
    energy = ((joints - target_mm) ** 2).sum()
    if penetration is not None:
        energy = energy + penetration.energy(model, betas, full_pose, transl)
    energy = energy + w.betas * (betas ** 2).sum() + w.pose * (pose ** 2).sum()
    if frames > 1:
        energy = energy + w.smooth * ((pose[1:] - pose[:-1]) ** 2).sum()
    if frames > 2:
        accel = joints[2:] - 2 * joints[1:-1] + joints[:-2]
        energy = energy + w.accel * ((accel ** 2).sum(-1) + 1e-12).sqrt().sum()
    return energy


@dataclass(frozen=True)
class VertexSubset:
    """Some of the hand's vertices, reduced to what skinning them needs: template (P,3),
    shapedirs (P,3,S), posedirs (P,3,135), weights (P,16)."""

    template: torch.Tensor
    shapedirs: torch.Tensor
    posedirs: torch.Tensor
    weights: torch.Tensor

    @classmethod
    def of(cls, hand: HandModel, ids: torch.Tensor) -> "VertexSubset":
        return cls(hand.v_template[ids], hand.shapedirs[ids], hand.posedirs[ids], hand.weights[ids])

    def posed(self, model: JointModel, betas: torch.Tensor, full_pose: torch.Tensor,
              transl: torch.Tensor) -> torch.Tensor:
        """The vertices posed as :class:`HandModel` poses them (MANO's blend shapes and
        linear blend skinning on the rest joints of ``model``). betas (1,S), full_pose
        (T,48), transl (T,3) -> (T,P,3) m."""
        batch = full_pose.shape[0]
        betas = betas.expand(batch, -1)
        rest = model.rest_joints + blend_shapes(betas, model.joint_shapedirs[..., : betas.shape[-1]])
        rot = axis_angle_to_matrix(full_pose.reshape(batch, -1, 3))
        shaped = self.template + blend_shapes(betas, self.shapedirs[..., : betas.shape[-1]]) + pose_offsets(rot, self.posedirs)
        return skin(shaped, forward_kinematics(rot, rest, PARENTS_16), rest, self.weights) + transl[:, None]


def penetration_grid(obj: ObjectTrack, local_vertices: torch.Tensor) -> DistanceGrid | None:
    """The object's distance grid over the box where the hand's vertices (T,V,3, object
    frame) come within ``REACH`` of the object's box; None when they never do."""
    verts = local_vertices.detach().double().reshape(-1, 3).cpu().numpy()
    margin = 2 * GRID_PITCH
    lo = np.maximum(verts.min(0) - REACH, obj.bounds[0] - margin)
    hi = np.minimum(verts.max(0) + REACH, obj.bounds[1] + margin)
    if np.any(lo >= hi):
        return None
    return DistanceGrid.sample(obj.signed_distance, lo, hi, GRID_PITCH, local_vertices.dtype)


def fit_mano(hand: HandModel, target_joints: torch.Tensor, weights: FitWeights = FitWeights(), *,
             optimizer: str = "lbfgs", iterations: int = 5, lr: float = 0.01,
             init_from_ik: bool = True, obj: ObjectTrack | None = None,
             penetration_steps: int = 2, betas: torch.Tensor | None = None) -> FitResult:
    """Fit one sequence. hand: a full-pose, flat_hand_mean :class:`HandModel`;
    target_joints (T,21,3) metres (any frame). ``optimizer`` "lbfgs" (``iterations`` outer
    steps of up to 10 inner iterations, strong-Wolfe line search) or "adam" (``iterations``
    steps at ``lr``). ``init_from_ik=False`` starts from the flat hand at the wrist.
    ``obj`` (same world and frames as the targets) with ``weights.penetration`` > 0 adds
    the penetration term for ``penetration_steps`` L-BFGS steps after the joint fit. ``betas``
    (S,): the subject's shape, given: held fixed (not fitted, not regularized), only the poses
    and translations are fitted."""
    if target_joints.dim() != 3 or target_joints.shape[1:] != (NUM_JOINTS, 3):
        raise FitInputError(f"target joints must have shape (T, 21, 3), got {tuple(target_joints.shape)}")
    if not torch.isfinite(target_joints).all():
        raise FitInputError("target joints contain NaN or infinite values")
    if optimizer not in ("lbfgs", "adam"):
        raise ValueError(f"optimizer must be 'lbfgs' or 'adam', got {optimizer!r}")
    if weights.penetration < 0 or penetration_steps < 0:
        raise ValueError(f"the penetration weight and steps must be >= 0, got {weights.penetration} and "
                         f"{penetration_steps}")
    dtype = hand.v_template.dtype
    target = target_joints.to(dtype=dtype, device=hand.v_template.device)
    frames = target.shape[0]
    if obj is not None and (obj.rotations.shape != (frames, 3, 3) or obj.translations.shape != (frames, 3)):
        raise FitInputError(f"object poses must have shapes ({frames}, 3, 3) and ({frames}, 3), got "
                            f"{tuple(obj.rotations.shape)} and {tuple(obj.translations.shape)}")
    joint_model = JointModel.from_hand(hand)
    given = betas
    if given is not None and tuple(given.shape) != (hand.num_betas,):
        raise FitInputError(f"the given shape must have {hand.num_betas} betas, got shape {tuple(given.shape)}")
    with torch.no_grad():
        if init_from_ik:
            betas, orient, pose, transl = initial_parameters(hand, joint_model, target, beta_weight=weights.betas,
                                                             betas=given)
        else:
            shape = target.new_zeros(1, hand.num_betas) if given is None else given.to(target).reshape(1, -1)
            rest_wrist = hand(target.new_zeros(1, 3), target.new_zeros(1, 45), shape).joints[0, 0]
            betas, orient, pose = shape, target.new_zeros(frames, 3), target.new_zeros(frames, 45)
            transl = target[:, 0] - rest_wrist
    params = [betas.clone(), orient.clone(), pose.clone(), transl.clone()]
    for p in params[1:] if given is not None else params:
        p.requires_grad_(True)
    if given is not None:
        weights = dataclasses.replace(weights, betas=0.0)   # a fixed shape is not regularized
    target_mm = target * 1000.0
    penetration = None

    def closure() -> torch.Tensor:
        opt.zero_grad(set_to_none=True)
        energy = _energy(joint_model, target_mm, *params, weights, penetration)
        energy.backward()
        return energy

    free = params[1:] if given is not None else params

    def lbfgs() -> torch.optim.LBFGS:
        return torch.optim.LBFGS(free, lr=1.0, max_iter=10, history_size=20, line_search_fn="strong_wolfe",
                                 tolerance_grad=1e-9, tolerance_change=1e-12)

    opt = lbfgs() if optimizer == "lbfgs" else torch.optim.Adam(free, lr=lr)
    for _ in range(iterations):
        opt.step(closure)
    if obj is not None and weights.penetration > 0 and penetration_steps > 0:
        rot = torch.as_tensor(obj.rotations, dtype=dtype, device=target.device)
        trans = torch.as_tensor(obj.translations, dtype=dtype, device=target.device)
        def local_vertices() -> torch.Tensor:
            with torch.no_grad():
                return to_object_frame(hand(params[1], params[2], params[0].expand(frames, -1), params[3]).vertices,
                                       rot, trans)

        verts = local_vertices()
        grid = penetration_grid(obj, verts)
        for step in range(penetration_steps if grid is not None else 0):
            if step:
                verts = local_vertices()
            with torch.no_grad():
                ids = torch.nonzero((grid(verts) < REACH).any(0)).reshape(-1)
            if len(ids) == 0:
                break
            penetration = _Penetration(grid, rot, trans, weights.penetration, VertexSubset.of(hand, ids))
            opt = lbfgs()
            opt.step(closure)
    betas, orient, pose, transl = (p.detach() for p in params)
    with torch.no_grad():
        energy = float(_energy(joint_model, target_mm, betas, orient, pose, transl, weights, penetration))
        out = hand(orient, pose, betas.expand(frames, -1), transl)
    error = float((out.joints - target).norm(dim=-1).mean()) * 1000.0
    return FitResult(betas[0], orient, pose, transl, out.vertices, out.joints, error, energy)
