"""The Joint Initialization Network: one frame's cube crop and trajectory -> 21 joints.

Units. Lengths enter and leave the network in units of ``length_scale`` (default 0.1 m,
about a hand's length): the cube points and the trajectory's position channels are
divided by it, the joints it outputs multiplied by it. In metres the crop's coordinates
(~0.05) are ~20x smaller than the unit normals beside them; on the default data this
scaling lowers the val MPJPE of the initializer from 13.3 to 12.0 mm.
"""

from __future__ import annotations

from typing import Sequence

import torch
from torch import nn

from model.pointnet import ObjectEncoder

TRAJ_DIM = 252
NUM_JOINTS = 21


def trajectory_length_mask(traj_dim: int = TRAJ_DIM) -> torch.Tensor:
    """(traj_dim,) bool, True on the channels of the trajectory feature that are lengths
    (metres). The layout of :func:`pipeline.geometry.trajectory_feature.trajectory_features`: per time
    offset 12 channels, 3 nearest-point offset + 3 wrist offset (lengths), then a 6-D
    rotation (unitless)."""
    if traj_dim % 12:
        raise ValueError(f"a trajectory feature has 12 channels per time offset, got width {traj_dim}")
    mask = torch.zeros(traj_dim // 12, 12, dtype=torch.bool)
    mask[:, :6] = True
    return mask.reshape(traj_dim)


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
        length_scale: metres per network length unit (see the module docstring).
        shape_dim: 0 (no shape input) or the hand model's number of shape coefficients:
            the subject's MANO beta (S,) joins the MLP's input in every frame.
        shape_dropout: in training, the probability that a sequence's beta is replaced by
            zeros (the mean shape), so the network also learns the hand of unknown shape it
            is fed when no beta is given.
    """

    def __init__(self, object_hidden: Sequence[int] = (64, 128), object_dim: int = 64,
                 hidden: Sequence[int] = (128, 256, 128), dropout: float = 0.1,
                 traj_dim: int = TRAJ_DIM, length_scale: float = 0.1, shape_dim: int = 0,
                 shape_dropout: float = 0.0) -> None:
        super().__init__()
        if not length_scale > 0:
            raise ValueError(f"length_scale must be positive, got {length_scale}")
        if shape_dim < 0 or not 0.0 <= shape_dropout <= 1.0:
            raise ValueError(f"shape_dim must be >= 0 and shape_dropout in [0, 1], got {shape_dim}, {shape_dropout}")
        self.config = {"object_hidden": list(object_hidden), "object_dim": object_dim,
                       "hidden": list(hidden), "dropout": dropout, "traj_dim": traj_dim,
                       "length_scale": length_scale}
        if shape_dim:   # recorded only when used: a shape-blind model file stays as it was
            self.config.update(shape_dim=int(shape_dim), shape_dropout=float(shape_dropout))
        self.length_scale, self.shape_dim, self.shape_dropout = length_scale, int(shape_dim), float(shape_dropout)
        traj_scale = torch.where(trajectory_length_mask(traj_dim), 1.0 / length_scale, 1.0)
        self.register_buffer("traj_scale", traj_scale, persistent=False)
        self.object_encoder = ObjectEncoder(object_hidden, object_dim)
        self.head = mlp((object_dim + traj_dim + self.shape_dim, *hidden, (NUM_JOINTS - 1) * 3), dropout)

    def forward(self, traj: torch.Tensor, cube: torch.Tensor, cube_valid: torch.Tensor,
                betas: torch.Tensor | None = None) -> torch.Tensor:
        """traj (B,T,252); cube (B,T,N,6) metres, wrist frame; cube_valid (B,T) bool;
        betas (B,S) the subjects' shapes (read only when ``shape_dim``; None: zeros, the
        mean shape) -> joints (B,T,21,3) metres in the wrist frame, joint 0 exactly 0."""
        scale = self.length_scale
        feature = self.object_encoder(torch.cat([cube[..., :3] / scale, cube[..., 3:]], -1), cube_valid)
        inputs = [feature, traj * self.traj_scale]
        if self.shape_dim:
            inputs.append(self._shape_input(betas, traj))
        out = self.head(torch.cat(inputs, -1)).unflatten(-1, (NUM_JOINTS - 1, 3)) * scale
        return torch.cat([out.new_zeros(out.shape[:-2] + (1, 3)), out], -2)

    def _shape_input(self, betas: torch.Tensor | None, traj: torch.Tensor) -> torch.Tensor:
        """(B,T,S): each sequence's beta in every frame; zeros for None, and in training for
        a ``shape_dropout`` share of the sequences."""
        b, t = traj.shape[:2]
        if betas is None:
            return traj.new_zeros(b, t, self.shape_dim)
        if betas.shape != (b, self.shape_dim):
            raise ValueError(f"betas must have shape ({b}, {self.shape_dim}), got {tuple(betas.shape)}")
        betas = betas.to(traj.dtype)
        if self.training and self.shape_dropout:
            betas = betas * (torch.rand(b, 1, device=betas.device) >= self.shape_dropout).to(betas.dtype)
        return betas[:, None].expand(b, t, self.shape_dim)
