"""The 21 joints of a posed MANO-format hand without posing its whole mesh.

Forward kinematics over the 16-joint tree plus skinning of the five fingertip vertices
only: what the frames stage (ground-truth joints of every MoCap frame) and MANO fitting
need, an order of magnitude cheaper than :class:`pipeline.hand.layer.HandModel` on the
full mesh, and equal to its ``joints`` (tested to 1e-12 m).
"""

from __future__ import annotations

from dataclasses import dataclass

import torch

from pipeline.geometry.rotations import axis_angle_to_matrix
from pipeline.hand.kinematic_tree import PARENTS_16
from pipeline.hand.layer import HandModel
from pipeline.hand.lbs import blend_shapes, pose_offsets


@dataclass(frozen=True)
class JointModel:
    """The hand model reduced to what posing its 21 joints needs (built once per fit by
    :meth:`from_hand`): rest joints and their shape directions (MANO regresses joints from
    the shaped template, which is linear in beta), and the five fingertip vertices'
    template, shape and pose directions and skinning weights. Shapes: S shape components."""

    rest_joints: torch.Tensor       # (16,3)
    joint_shapedirs: torch.Tensor   # (16,3,S)
    tip_template: torch.Tensor      # (5,3)
    tip_shapedirs: torch.Tensor     # (5,3,S)
    tip_posedirs: torch.Tensor      # (5,3,135)
    tip_weights: torch.Tensor       # (5,16)

    @classmethod
    def from_hand(cls, hand: HandModel) -> "JointModel":
        if not hand.flat_hand_mean or hand.num_pca_comps:
            raise ValueError("fitting needs a full-pose, flat_hand_mean hand model")
        ids = hand.tip_vertex_ids
        return cls(hand.j_regressor @ hand.v_template, torch.einsum("jv,vcs->jcs", hand.j_regressor, hand.shapedirs),
                   hand.v_template[ids], hand.shapedirs[ids], hand.posedirs[ids], hand.weights[ids])


def posed_joints(model: JointModel, betas: torch.Tensor, full_pose: torch.Tensor,
                 transl: torch.Tensor) -> torch.Tensor:
    """The 21 joints of :class:`HandModel` without posing the whole mesh: forward
    kinematics one tree level at a time (wrist; finger bases; middles; distal joints), the
    tips by skinning only their five vertices. betas (B,S) or (1,S), full_pose (B,48)
    axis-angle, transl (B,3) -> (B,21,3) metres; equal to ``hand(...).joints``."""
    batch = full_pose.shape[0]
    betas = betas.expand(batch, -1)
    rest = model.rest_joints + blend_shapes(betas, model.joint_shapedirs[..., : betas.shape[-1]])  # (B,16,3)
    rot = axis_angle_to_matrix(full_pose.reshape(batch, -1, 3))  # (B,16,3,3) local
    glob: list = [rot[:, 0]] + [None] * (len(PARENTS_16) - 1)
    pos: list = [rest[:, 0]] + [None] * (len(PARENTS_16) - 1)
    for level in _tree_levels():
        parents = [PARENTS_16[k] for k in level]
        g_par = torch.stack([glob[p] for p in parents], 1)  # (B,L,3,3)
        p_par = torch.stack([pos[p] for p in parents], 1)
        bone = rest[:, list(level)] - rest[:, parents]
        level_pos = p_par + (g_par @ bone[..., None])[..., 0]
        level_rot = g_par @ rot[:, list(level)]
        for i, k in enumerate(level):
            glob[k], pos[k] = level_rot[:, i], level_pos[:, i]
    g_all, p_all = torch.stack(glob, 1), torch.stack(pos, 1)
    tips_rest = (model.tip_template + blend_shapes(betas, model.tip_shapedirs[..., : betas.shape[-1]])
                 + pose_offsets(rot, model.tip_posedirs))  # (B,5,3)
    # skinning: sum_j w_j (G_j (v - rest_j) + pos_j)
    per_joint = (g_all[:, None] @ (tips_rest[:, :, None] - rest[:, None])[..., None])[..., 0] + p_all[:, None]
    tips = (model.tip_weights[None, :, :, None] * per_joint).sum(2)
    return torch.cat([p_all, tips], 1) + transl[:, None]


def _tree_levels() -> tuple[tuple[int, ...], ...]:
    """The 16-joint tree's joints below the root, grouped by depth: ((1,4,7,10,13), ...)."""
    depth = [0] * len(PARENTS_16)
    for k in range(1, len(PARENTS_16)):
        depth[k] = depth[PARENTS_16[k]] + 1
    return tuple(tuple(k for k in range(len(PARENTS_16)) if depth[k] == d) for d in range(1, max(depth) + 1))
