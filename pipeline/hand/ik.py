"""The paper's analytic inverse kinematics over the 21-joint tree.

Given target joint positions, each joint's local rotation is the minimal rotation (axis
= cross product, angle from the dot product) that aligns its template bone -- to its
single child -- with the target bone, after the rotations of its ancestors. The joint's
template frame T_k has that accumulated rotation and the joint's position as translation,
the same convention as :class:`pipeline.hand.layer.HandOutput.transforms` (a fingertip
takes its parent's rotation). Twist about a bone is unobservable from positions, so IK
returns the twist-free solution.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch

from pipeline.geometry.rotations import minimal_rotation
from pipeline.hand.kinematic_tree import CHILD_21, NUM_MANO_JOINTS, PARENTS_21


@dataclass
class IKResult:
    """local_rotations (B,16,3,3): joint 0's is the root rotation given; global_rotations
    (B,21,3,3); frames (B,21,4,4) = [global rotation | target joint position]."""

    local_rotations: torch.Tensor
    global_rotations: torch.Tensor
    frames: torch.Tensor


def analytic_ik(joints: torch.Tensor, template_joints: torch.Tensor,
                root_rotation: torch.Tensor | None = None) -> IKResult:
    """joints (B,21,3) targets; template_joints (21,3) or (B,21,3) rest joints (e.g. the
    flat, zero-shape hand); root_rotation (B,3,3), default identity (joints already in the
    wrist's canonical frame). Metres."""
    batch = joints.shape[0]
    template = template_joints.expand(batch, -1, -1) if template_joints.dim() == 2 else template_joints
    eye = torch.eye(3, dtype=joints.dtype, device=joints.device).expand(batch, 3, 3)
    root = eye if root_rotation is None else root_rotation
    glob = [root] + [None] * 20
    local = [root]
    for k in range(1, NUM_MANO_JOINTS):
        child = CHILD_21[k - 1]
        parent_rot = glob[PARENTS_21[k]]
        target = joints[:, child] - joints[:, k]
        rest = template[:, child] - template[:, k]
        # express the target bone in the parent's frame, then align the rest bone with it
        local_k = minimal_rotation(rest, (parent_rot.transpose(-1, -2) @ target[..., None])[..., 0])
        local.append(local_k)
        glob[k] = parent_rot @ local_k
    for k in range(NUM_MANO_JOINTS, len(PARENTS_21)):
        glob[k] = glob[PARENTS_21[k]]
    global_rotations = torch.stack(glob, 1)
    frames = torch.zeros(batch, len(PARENTS_21), 4, 4, dtype=joints.dtype, device=joints.device)
    frames[..., :3, :3] = global_rotations
    frames[..., :3, 3] = joints
    frames[..., 3, 3] = 1
    return IKResult(torch.stack(local, 1), global_rotations, frames)


def chain_positions(global_rotations: torch.Tensor, template_joints: torch.Tensor,
                    root_position: torch.Tensor) -> torch.Tensor:
    """Joint positions (B,21,3) rebuilt from global rotations (B,21,3,3): each bone is its
    parent's rotation applied to the template bone; root_position (B,3)."""
    batch = global_rotations.shape[0]
    template = template_joints.expand(batch, -1, -1) if template_joints.dim() == 2 else template_joints
    pos = [root_position]
    for k in range(1, len(PARENTS_21)):
        p = PARENTS_21[k]
        bone = template[:, k] - template[:, p]
        pos.append(pos[p] + (global_rotations[:, p] @ bone[..., None])[..., 0])
    return torch.stack(pos, 1)
