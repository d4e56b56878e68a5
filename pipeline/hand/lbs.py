"""Linear blend skinning as pure torch functions (MANO's model, batched, differentiable).

Shapes: B batch, V vertices, J joints, S shape components. Units: metres, radians.
"""

from __future__ import annotations

from typing import Sequence

import torch

from pipeline.geometry.rotations import axis_angle_to_matrix


def blend_shapes(betas: torch.Tensor, shapedirs: torch.Tensor) -> torch.Tensor:
    """Shape offsets. betas (B,S), shapedirs (V,3,S) -> (B,V,3)."""
    return torch.einsum("bs,vcs->bvc", betas, shapedirs)


def pose_feature(rot_mats: torch.Tensor) -> torch.Tensor:
    """MANO's pose-corrective input: (R_k - I) of the non-root joints, flattened row-major.

    rot_mats (B,J,3,3) local rotations -> (B, 9*(J-1)).
    """
    eye = torch.eye(3, dtype=rot_mats.dtype, device=rot_mats.device)
    return (rot_mats[:, 1:] - eye).reshape(rot_mats.shape[0], -1)


def pose_offsets(rot_mats: torch.Tensor, posedirs: torch.Tensor) -> torch.Tensor:
    """Pose blend shapes. rot_mats (B,J,3,3), posedirs (V,3,9*(J-1)) -> (B,V,3)."""
    return torch.einsum("bp,vcp->bvc", pose_feature(rot_mats), posedirs)


def vertices_to_joints(j_regressor: torch.Tensor, vertices: torch.Tensor) -> torch.Tensor:
    """Regress joints. j_regressor (J,V), vertices (B,V,3) -> (B,J,3)."""
    return torch.einsum("jv,bvc->bjc", j_regressor, vertices)


def forward_kinematics(rot_mats: torch.Tensor, rest_joints: torch.Tensor,
                       parents: Sequence[int]) -> torch.Tensor:
    """World frames of a kinematic tree.

    rot_mats (B,J,3,3) local rotations (joint 0's = global orientation), rest_joints (B,J,3)
    rest positions, parents length J with parents[0] = -1 and parents[k] < k.
    Returns (B,J,4,4): rotation = product of the local rotations from the root to the joint
    (its own included), translation = the posed joint position (root stays at its rest
    position).
    """
    parents = list(parents)
    offsets = rest_joints.clone()
    offsets[:, 1:] = rest_joints[:, 1:] - rest_joints[:, parents[1:]]
    frames = [_homogeneous(rot_mats[:, 0], offsets[:, 0])]
    for k in range(1, len(parents)):
        frames.append(frames[parents[k]] @ _homogeneous(rot_mats[:, k], offsets[:, k]))
    return torch.stack(frames, 1)


def _homogeneous(rot: torch.Tensor, transl: torch.Tensor) -> torch.Tensor:
    """rot (B,3,3), transl (B,3) -> (B,4,4)."""
    top = torch.cat([rot, transl[..., None]], -1)
    bottom = torch.zeros_like(top[:, :1])
    bottom[..., 3] = 1
    return torch.cat([top, bottom], -2)


def skin(vertices: torch.Tensor, frames: torch.Tensor, rest_joints: torch.Tensor,
         weights: torch.Tensor) -> torch.Tensor:
    """Move rest-pose vertices with the joints' world frames.

    vertices (B,V,3) (shaped and pose-corrected), frames (B,J,4,4) from
    :func:`forward_kinematics`, rest_joints (B,J,3), weights (V,J) -> (B,V,3).
    """
    rot = frames[..., :3, :3]
    rel = torch.cat([rot, (frames[..., :3, 3] - (rot @ rest_joints[..., None])[..., 0])[..., None]], -1)  # (B,J,3,4)
    blended = torch.einsum("vj,bjrc->bvrc", weights, rel)
    return (blended[..., :3] @ vertices[..., None])[..., 0] + blended[..., 3]


def lbs(betas: torch.Tensor, full_pose: torch.Tensor, v_template: torch.Tensor,
        shapedirs: torch.Tensor, posedirs: torch.Tensor, j_regressor: torch.Tensor,
        parents: Sequence[int], weights: torch.Tensor):
    """The MANO forward model.

    betas (B,S); full_pose (B,3J) axis-angle, global orientation first; v_template (V,3);
    shapedirs (V,3,S); posedirs (V,3,9(J-1)); j_regressor (J,V); weights (V,J).
    Returns (vertices (B,V,3), joints (B,J,3), frames (B,J,4,4)), before translation.
    Joints are regressed from the shaped template (no pose correctives), as in MANO.
    """
    batch = full_pose.shape[0]
    v_shaped = v_template[None] + blend_shapes(betas, shapedirs)
    rest_joints = vertices_to_joints(j_regressor, v_shaped)
    rot_mats = axis_angle_to_matrix(full_pose.reshape(batch, -1, 3))
    v_posed = v_shaped + pose_offsets(rot_mats, posedirs)
    frames = forward_kinematics(rot_mats, rest_joints, parents)
    vertices = skin(v_posed, frames, rest_joints, weights)
    return vertices, frames[..., :3, 3], frames
