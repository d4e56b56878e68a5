"""PointNet encoders: the cube-sensor object encoder and the joint-local point-set encoder.

Both apply the same small MLP to every point (a 1x1 convolution, written as ``nn.Linear``
on the channel axis, which is the same map) and pool over the points, so the output does
not depend on the order of the points. Points are ``(x, y, z, nx, ny, nz)`` in metres and
unit normals.
"""

from __future__ import annotations

from typing import Sequence

import torch
from torch import nn


def _point_mlp(widths: Sequence[int], layer_norm: bool, last_activation: bool) -> nn.Sequential:
    """Per-point MLP widths[0] -> ... -> widths[-1] (ReLU between layers, optional LayerNorm)."""
    layers: list[nn.Module] = []
    for i, (c_in, c_out) in enumerate(zip(widths[:-1], widths[1:])):
        layers.append(nn.Linear(c_in, c_out))
        last = i == len(widths) - 2
        if layer_norm and (not last or last_activation):
            layers.append(nn.LayerNorm(c_out))
        if not last or last_activation:
            layers.append(nn.ReLU())
    return nn.Sequential(*layers)


class ObjectEncoder(nn.Module):
    """Global feature of the cube-sensor crop: per-point 6 -> hidden... (LayerNorm, ReLU),
    max-pool over the points, Linear -> ``out_dim``.

    Published sizes: hidden (64, 128), out_dim 64.
    """

    def __init__(self, hidden: Sequence[int] = (64, 128), out_dim: int = 64) -> None:
        super().__init__()
        self.point_mlp = _point_mlp((6, *hidden), layer_norm=True, last_activation=True)
        self.head = nn.Linear(hidden[-1], out_dim)
        self.out_dim = out_dim

    def forward(self, cube: torch.Tensor, valid: torch.Tensor | None = None) -> torch.Tensor:
        """cube (..., N, 6) points + normals (metres, wrist frame); valid (...) bool, False
        where the crop is empty: those frames get an all-zero input, as in the published
        code (their feature is then the network's response to zeros). -> (..., out_dim)."""
        if valid is not None:
            cube = cube * valid.to(cube.dtype)[..., None, None]
        return self.head(self.point_mlp(cube).max(-2).values)


class JointPointNet(nn.Module):
    """Feature of one joint's sphere-sensor point set: per-point 7 -> widths (ReLU between
    layers), the 7th input channel being the validity mask, then the mean over the valid
    points. Only valid points are computed (gathered, pooled by index_add), which is the
    published dense masked mean exactly: padded points never reach the output, an empty
    set gives exactly zero, and the mask channel of every computed point is 1.

    Published widths: (64, 128, 128).
    """

    def __init__(self, widths: Sequence[int] = (64, 128, 128)) -> None:
        super().__init__()
        self.point_mlp = _point_mlp((7, *widths), layer_norm=False, last_activation=False)
        self.out_dim = widths[-1]

    def forward(self, points: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        """points (..., K, 6) in the joint's frame, mask (..., K) bool -> (..., out_dim)."""
        lead, k = points.shape[:-2], points.shape[-2]
        flat_mask = mask.reshape(-1, k)
        set_index, point_index = flat_mask.nonzero(as_tuple=True)
        valid = points.reshape(-1, k, 6)[set_index, point_index]  # (P,6)
        feats = self.point_mlp(torch.cat([valid, valid.new_ones(len(valid), 1)], -1))  # (P,C)
        total = feats.new_zeros(flat_mask.shape[0], self.out_dim).index_add_(0, set_index, feats)
        count = flat_mask.sum(-1, keepdim=True).clamp(min=1).to(feats.dtype)
        return (total / count).reshape(*lead, self.out_dim)
