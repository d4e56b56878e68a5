"""The Joint Initialization Network: one frame's cube crop and trajectory -> 21 joints."""

from __future__ import annotations

from typing import Sequence

import torch
from torch import nn

from model.pointnet import ObjectEncoder

TRAJ_DIM = 252
NUM_JOINTS = 21


def mlp(widths: Sequence[int], dropout: float) -> nn.Sequential:
    """Linear -> LayerNorm -> ReLU -> Dropout for each hidden width; the last Linear is bare.

    widths = (in, hidden..., out).
    """
    layers: list[nn.Module] = []
    for c_in, c_out in zip(widths[:-2], widths[1:-1]):
        layers += [nn.Linear(c_in, c_out), nn.LayerNorm(c_out), nn.ReLU(), nn.Dropout(dropout)]
    layers.append(nn.Linear(widths[-2], widths[-1]))
    return nn.Sequential(*layers)


class JointInitNet(nn.Module):
    """Per frame: object feature (cube PointNet) concatenated with the trajectory feature
    -> MLP -> the 20 non-wrist joints; the wrist is fixed at 0 (wrist canonical frame).

    Args:
        object_hidden, object_dim: the cube encoder's per-point widths and output width.
        hidden: the MLP's hidden widths (published 128, 256, 128).
        dropout: dropout after each hidden layer (published 0.1).
        traj_dim: width of the trajectory feature (252).
    """

    def __init__(self, object_hidden: Sequence[int] = (64, 128), object_dim: int = 64,
                 hidden: Sequence[int] = (128, 256, 128), dropout: float = 0.1,
                 traj_dim: int = TRAJ_DIM) -> None:
        super().__init__()
        self.config = {"object_hidden": list(object_hidden), "object_dim": object_dim,
                       "hidden": list(hidden), "dropout": dropout, "traj_dim": traj_dim}
        self.object_encoder = ObjectEncoder(object_hidden, object_dim)
        self.head = mlp((object_dim + traj_dim, *hidden, (NUM_JOINTS - 1) * 3), dropout)

    def forward(self, traj: torch.Tensor, cube: torch.Tensor, cube_valid: torch.Tensor) -> torch.Tensor:
        """traj (B,T,252); cube (B,T,N,6) metres, wrist frame; cube_valid (B,T) bool
        -> joints (B,T,21,3) metres in the wrist frame, joint 0 exactly 0."""
        feature = self.object_encoder(cube, cube_valid)
        out = self.head(torch.cat([feature, traj], -1)).unflatten(-1, (NUM_JOINTS - 1, 3))
        return torch.cat([out.new_zeros(out.shape[:-2] + (1, 3)), out], -2)
