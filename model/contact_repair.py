"""Contact repair of a hand fitted to captured joints: penetration pulled out, the finger pads
the capture puts on the object kept on its surface, the joints moved as little as possible.

Real captures retargeted to another hand (myosuite's MyoHand takes of GRAB) are right in their
joints and poor in their contact: the fitted hand sits millimetres inside the object where
the person touched it. The repair starts from the joint fit (:func:`model.fit_mano.fit_mano`:
one shape per take, the temporal terms) and minimizes, distances in millimetres,

    E = sum_t sum_j |J_tj - target_tj|^2                       (the captured joints)
        + w_beta |beta|^2 + w_pose sum_t |theta_t|^2
        + w_smooth sum_t |theta_{t+1} - theta_t|^2 + w_accel sum_t sum_j |J_{t+1,j} - 2 J_tj + J_{t-1,j}|
        + w_pen sum_t sum_v min(d_tv, 0)^2                      (no vertex inside the object)
        + w_con sum_{(t,k) in C} (min_{v in P_k} d_tv)^2         (contact pads on the surface)

over the shape, poses and translations, where d_tv is vertex v's signed distance to the
object (negative inside; the fit's :class:`pipeline.geometry.distance_grid.DistanceGrid`), P_k
the pad of finger k (the vertices its distal joint moves most) and C the (frame, finger)
pairs whose pad the joint fit puts within ``contact_mm`` of the surface or inside it: the
fingers the capture has touching the object. The set C is fixed from the joint fit, so the
repair neither invents nor drops a contact.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from model.fit_mano import (REACH, FitResult, FitWeights, ObjectTrack, VertexSubset, penetration_grid)
from pipeline.geometry.object_frame import to_object_frame
from pipeline.hand.joints import JointModel, posed_joints
from pipeline.hand.kinematic_tree import TIP_ORDER, TIP_PARENTS
from pipeline.hand.layer import HandModel


@dataclass(frozen=True)
class RepairParams:
    """contact_mm: a finger pad within this distance of the surface (or inside) in the joint
    fit is a contact to keep; penetration: w_pen (per vertex and frame, mm^2); contact: w_con
    (per contact pad and frame, mm^2); steps: L-BFGS outer steps (up to 10 iterations each; the
    vertex subset and the grid are renewed between steps)."""

    contact_mm: float = 5.0
    penetration: float = 30.0
    contact: float = 30.0
    steps: int = 4

    def __post_init__(self) -> None:
        if self.contact_mm < 0 or self.penetration < 0 or self.contact < 0 or self.steps < 0:
            raise ValueError(f"repair params must be >= 0, got {self}")


def finger_pads(hand: HandModel) -> list[np.ndarray]:
    """Per finger in ``TIP_ORDER`` (thumb, index, middle, ring, pinky): the vertex ids whose
    largest skinning weight is that finger's distal joint (its last phalanx), (P_k,) int."""
    dominant = hand.weights.argmax(-1).numpy()
    return [np.nonzero(dominant == joint)[0] for joint in TIP_PARENTS]


@dataclass(frozen=True)
class RepairResult:
    """The repaired fit (:class:`FitResult`, its ``joint_error_mm`` against the captured
    targets) and the contacts it kept: ``contacts`` (T,5) bool, the (frame, finger) pairs
    of C in ``TIP_ORDER``."""

    fit: FitResult
    contacts: np.ndarray


def _signed_distances(grid, vertices: torch.Tensor, rot: torch.Tensor, trans: torch.Tensor) -> torch.Tensor:
    """(T,P,3) world vertices -> (T,P) signed distances, mm."""
    return grid(to_object_frame(vertices, rot, trans)) * 1000.0


def repair_contact(hand: HandModel, fit: FitResult, target_joints: torch.Tensor, obj: ObjectTrack,
                   weights: FitWeights = FitWeights(), params: RepairParams = RepairParams()) -> RepairResult:
    """Repair ``fit`` (of ``target_joints`` (T,21,3) m, world) against ``obj`` (same world and
    frames): the energy of the module docstring with the fit's regularizer ``weights`` (its
    own penetration weight is replaced by ``params.penetration``). Returns the repaired fit
    and the contact set; with ``params.steps`` 0, or the hand never near the object, the fit
    unchanged."""
    dtype = hand.v_template.dtype
    target = torch.as_tensor(target_joints, dtype=dtype)
    frames = target.shape[0]
    rot = torch.as_tensor(obj.rotations, dtype=dtype)
    trans = torch.as_tensor(obj.translations, dtype=dtype)
    joint_model = JointModel.from_hand(hand)
    pads = [torch.as_tensor(p, dtype=torch.long) for p in finger_pads(hand)]
    params_t = [fit.betas[None].clone(), fit.global_orient.clone(), fit.hand_pose.clone(), fit.transl.clone()]

    def world_vertices() -> torch.Tensor:
        with torch.no_grad():
            return hand(params_t[1], params_t[2], params_t[0].expand(frames, -1), params_t[3]).vertices

    verts = world_vertices()
    grid = penetration_grid(obj, to_object_frame(verts, rot, trans))
    contacts = np.zeros((frames, len(TIP_ORDER)), bool)
    if grid is None or params.steps == 0:
        return RepairResult(fit, contacts)
    with torch.no_grad():
        dist = _signed_distances(grid, verts, rot, trans)  # (T,V) mm
        contacts = torch.stack([dist[:, p].min(-1).values < params.contact_mm for p in pads], -1).numpy()
    target_mm = target * 1000.0
    w = weights
    contact_t = torch.as_tensor(contacts)
    pad_ids = torch.cat(pads)

    def energy(subset: VertexSubset, near: torch.Tensor, pad_index: list[torch.Tensor]) -> torch.Tensor:
        betas, orient, pose, transl = params_t
        full_pose = torch.cat([orient, pose], -1)
        joints = posed_joints(joint_model, betas, full_pose, transl) * 1000.0
        e = ((joints - target_mm) ** 2).sum() + w.betas * (betas ** 2).sum() + w.pose * (pose ** 2).sum()
        if frames > 1:
            e = e + w.smooth * ((pose[1:] - pose[:-1]) ** 2).sum()
        if frames > 2:
            accel = joints[2:] - 2 * joints[1:-1] + joints[:-2]
            e = e + w.accel * ((accel ** 2).sum(-1) + 1e-12).sqrt().sum()
        d = _signed_distances(grid, subset.posed(joint_model, betas, full_pose, transl), rot, trans)  # (T,P)
        e = e + params.penetration * (d[:, near].clamp(max=0.0) ** 2).sum()
        for k, index in enumerate(pad_index):
            if contact_t[:, k].any():
                e = e + params.contact * (d[contact_t[:, k]][:, index].min(-1).values ** 2).sum()
        return e

    for p in params_t:
        p.requires_grad_(True)
    for step in range(params.steps):
        if step:
            verts = world_vertices()
        with torch.no_grad():
            near_any = (_signed_distances(grid, verts, rot, trans) < REACH * 1000.0).any(0)
        ids = torch.unique(torch.cat([torch.nonzero(near_any).reshape(-1), pad_ids]))
        position = {int(v): i for i, v in enumerate(ids.tolist())}
        near = torch.as_tensor([bool(near_any[v]) for v in ids.tolist()])
        pad_index = [torch.as_tensor([position[int(v)] for v in p.tolist()], dtype=torch.long) for p in pads]
        subset = VertexSubset.of(hand, ids)
        opt = torch.optim.LBFGS(params_t, lr=1.0, max_iter=10, history_size=20, line_search_fn="strong_wolfe",
                                tolerance_grad=1e-9, tolerance_change=1e-12)

        def closure() -> torch.Tensor:
            opt.zero_grad(set_to_none=True)
            e = energy(subset, near, pad_index)
            e.backward()
            return e

        opt.step(closure)
    betas, orient, pose, transl = (p.detach() for p in params_t)
    with torch.no_grad():
        final = float(energy(subset, near, pad_index))
        out = hand(orient, pose, betas.expand(frames, -1), transl)
    error = float((out.joints - target).norm(dim=-1).mean()) * 1000.0
    return RepairResult(FitResult(betas[0], orient, pose, transl, out.vertices, out.joints, error, final), contacts)
