"""GRIP's two networks, CPU-sized: CNet (per-frame encoder, latent consistency over a window,
per-frame decoder -> 15 joint rotations + the 99-vertex interaction field) and RNet (one
refinement pass from CNet's pose and the distances of CNet's mesh to the object), plus the
zero-shape hand posed on a vertex subset (what the losses and RNet's input need).

Rotations are 6-D (:mod:`pipeline.geometry.rotations`: the matrix's first two rows); poses are
the 15 finger joints' local rotations, the wrist frame's identity at the root.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
from torch import nn

from pipeline.geometry.rotations import rotation_6d_to_matrix
from pipeline.hand.kinematic_tree import PARENTS_16
from pipeline.hand.layer import HandModel
from pipeline.hand.lbs import forward_kinematics, pose_offsets, vertices_to_joints


@dataclass(frozen=True)
class HandSubset:
    """The zero-shape hand restricted to vertices ``ids`` (K,): rest vertices (K,3), pose
    correctives (K,3,135), skinning weights (K,16) and the rest joints (16,3), metres."""

    ids: torch.Tensor
    rest: torch.Tensor
    posedirs: torch.Tensor
    weights: torch.Tensor
    rest_joints: torch.Tensor

    @staticmethod
    def of(hand: HandModel, ids: np.ndarray) -> "HandSubset":
        ids = torch.as_tensor(np.asarray(ids), dtype=torch.long)
        joints = vertices_to_joints(hand.j_regressor, hand.v_template[None])[0]
        return HandSubset(ids, hand.v_template[ids].float(), hand.posedirs[ids].float(), hand.weights[ids].float(),
                          joints.float())

    def vertices(self, rot: torch.Tensor) -> torch.Tensor:
        """Finger rotations (B,15,3,3) -> the subset's vertices (B,K,3) in the wrist frame
        (wrist joint at the origin, identity global orientation), metres."""
        return self._pose(rot)[0]

    def joints(self, rot: torch.Tensor) -> torch.Tensor:
        """Finger rotations (B,15,3,3) -> the 21 joints (B,21,3) in the wrist frame, metres: the
        16 MANO joints then the subset's vertices as the tips (the subset of the hand's
        ``tip_vertex_ids``), as :class:`pipeline.hand.layer.HandModel` orders them."""
        vertices, frames = self._pose(rot)
        return torch.cat([frames[..., :3, 3] - self.rest_joints[0], vertices], 1)

    def _pose(self, rot: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        b = rot.shape[0]
        eye = torch.eye(3, dtype=rot.dtype, device=rot.device).expand(b, 1, 3, 3)
        rots = torch.cat([eye, rot], 1)
        rest_joints = self.rest_joints.expand(b, -1, -1)
        posed = self.rest[None] + pose_offsets(rots, self.posedirs)
        frames = forward_kinematics(rots, rest_joints, PARENTS_16)
        rot_j = frames[..., :3, :3]
        rel = torch.cat([rot_j, frames[..., :3, 3:] - rot_j @ rest_joints[..., None]], -1)    # (B,16,3,4)
        blended = (self.weights @ rel.reshape(b, 16, 12)).reshape(b, -1, 3, 4)              # (B,K,3,4)
        moved = (blended[..., :3] * posed[:, :, None, :]).sum(-1) + blended[..., 3]        # = skin(...), faster
        return moved - self.rest_joints[0], frames


class ResBlock(nn.Module):
    """x + (Linear-BN-LeakyReLU(0.2)-Linear-BN)(x), then LeakyReLU(0.2); (N,width) -> (N,width)."""

    def __init__(self, width: int) -> None:
        super().__init__()
        self.body = nn.Sequential(nn.Linear(width, width), nn.BatchNorm1d(width), nn.LeakyReLU(0.2),
                                  nn.Linear(width, width), nn.BatchNorm1d(width))
        self.act = nn.LeakyReLU(0.2)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.act(x + self.body(x))


def mlp(in_dim: int, width: int, blocks: int, dropout: float = 0.0) -> nn.Sequential:
    """BatchNorm of the input, Linear-BN-LeakyReLU to ``width``, ``blocks`` residual blocks."""
    layers = [nn.BatchNorm1d(in_dim), nn.Linear(in_dim, width), nn.BatchNorm1d(width), nn.LeakyReLU(0.2)]
    layers += [ResBlock(width) for _ in range(blocks)]
    if dropout > 0:
        layers.append(nn.Dropout(dropout))
    return nn.Sequential(*layers)


def zero_linear(in_dim: int, out_dim: int) -> nn.Linear:
    """A linear layer that starts at output 0 (so a head starts at its offset)."""
    layer = nn.Linear(in_dim, out_dim)
    nn.init.zeros_(layer.weight)
    nn.init.zeros_(layer.bias)
    return layer


class CNet(nn.Module):
    """Window features (B,W,in_dim) -> pose 6-D (B,W,15,6) and interaction field (B,W,n_field)
    in [0,1]. Each frame is encoded alone to a latent (latent dims); the latents are summed
    along the window (z[k] += z[k-1]: frame k sees frames 0..k), then decoded per frame. The
    pose head starts at ``pose_offset`` (15,6), set to the mean pose before training."""

    def __init__(self, in_dim: int, width: int, latent: int, blocks: int, n_field: int, dropout: float) -> None:
        super().__init__()
        self.config = dict(in_dim=in_dim, width=width, latent=latent, blocks=blocks, n_field=n_field, dropout=dropout)
        self.encoder = nn.Sequential(mlp(in_dim, width, blocks, dropout), nn.Linear(width, latent))
        self.decoder = mlp(latent, width, blocks)
        self.pose_head = zero_linear(width, 15 * 6)
        self.field_head = nn.Linear(width, n_field)
        self.register_buffer("pose_offset", torch.eye(3)[:2].reshape(6).repeat(15, 1))

    def forward(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        b, w, f = x.shape
        z = self.encoder(x.reshape(b * w, f)).reshape(b, w, -1).cumsum(1)
        h = self.decoder(z.reshape(b * w, -1))
        pose = self.pose_head(h).reshape(b, w, 15, 6) + self.pose_offset
        return pose, torch.sigmoid(self.field_head(h)).reshape(b, w, -1)


class RNet(nn.Module):
    """CNet's pose 6-D (N,15,6) and exp(-50 d) of n_verts of its mesh's vertices (N,n_verts)
    -> the refined pose 6-D (N,15,6) (CNet's plus a correction that starts at 0)."""

    def __init__(self, n_verts: int, width: int, blocks: int) -> None:
        super().__init__()
        self.config = dict(n_verts=n_verts, width=width, blocks=blocks)
        self.body = mlp(15 * 6 + n_verts, width, blocks)
        self.head = zero_linear(width, 15 * 6)

    def forward(self, pose: torch.Tensor, near: torch.Tensor) -> torch.Tensor:
        x = torch.cat([pose.reshape(len(pose), -1), near], 1)
        return pose + self.head(self.body(x)).reshape(pose.shape)


class GripNet(nn.Module):
    """CNet and RNet together (``config`` rebuilds both)."""

    def __init__(self, in_dim: int, width: int = 512, latent: int = 64, cnet_blocks: int = 1, n_field: int = 99,
                 dropout: float = 0.3, rnet_verts: int = 256, rnet_width: int = 512, rnet_blocks: int = 2) -> None:
        super().__init__()
        self.config = dict(in_dim=in_dim, width=width, latent=latent, cnet_blocks=cnet_blocks, n_field=n_field,
                           dropout=dropout, rnet_verts=rnet_verts, rnet_width=rnet_width, rnet_blocks=rnet_blocks)
        self.cnet = CNet(in_dim, width, latent, cnet_blocks, n_field, dropout)
        self.rnet = RNet(rnet_verts, rnet_width, rnet_blocks)


def pose_matrices(pose6d: torch.Tensor) -> torch.Tensor:
    """(...,15,6) -> (...,15,3,3) rotation matrices (Gram-Schmidt)."""
    return rotation_6d_to_matrix(pose6d)
