"""A signed distance sampled on a lattice and interpolated trilinearly in torch.

The MANO fit's penetration term needs the distance of thousands of hand vertices to the
object at every optimizer iteration, with gradients: exact queries (open3d, ~2 us a point)
are too slow and not differentiable, so the distance is sampled once on a box around where
the hand is (:meth:`DistanceGrid.sample`) and interpolated with ``grid_sample``. Trilinear
interpolation of a 1-Lipschitz function is off by at most ``sqrt(3) * pitch`` and exact on
flat regions; its gradient points along the surface normal.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np
import torch
import torch.nn.functional as F


@dataclass(frozen=True)
class DistanceGrid:
    """lo (3,) m: the first lattice point; pitch (m); values (nx,ny,nz) signed distances
    (m, negative inside) at ``lo + pitch * (i, j, k)``."""

    lo: torch.Tensor
    pitch: float
    values: torch.Tensor

    @classmethod
    def sample(cls, signed_distance: Callable[[np.ndarray], np.ndarray], lo: np.ndarray, hi: np.ndarray,
               pitch: float, dtype: torch.dtype = torch.float32) -> "DistanceGrid":
        """Sample ``signed_distance`` ((N,3) -> (N,) m) on the lattice of ``pitch`` (m) from
        ``lo`` (3,) covering ``hi`` (3,), at least 2 points an axis."""
        if pitch <= 0:
            raise ValueError(f"grid pitch must be positive, got {pitch}")
        lo, hi = np.asarray(lo, np.float64), np.asarray(hi, np.float64)
        shape = np.maximum(np.ceil((hi - lo) / pitch).astype(int) + 1, 2)
        axes = [lo[i] + pitch * np.arange(shape[i]) for i in range(3)]
        points = np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, 3)
        values = np.asarray(signed_distance(points), np.float64).reshape(*shape)
        return cls(torch.as_tensor(lo, dtype=dtype), float(pitch), torch.as_tensor(values, dtype=dtype))

    @property
    def shape(self) -> tuple[int, int, int]:
        return tuple(self.values.shape)

    def __call__(self, points: torch.Tensor) -> torch.Tensor:
        """points (...,3) m, the grid's frame -> (...) signed distance (m), differentiable.
        Beyond the lattice: the value at the nearest lattice point plus the distance to it
        (a point there is never nearer the surface than that says minus the lattice gap)."""
        shape = points.shape[:-1]
        lo, values = self.lo.to(points), self.values.to(points)  # the points' dtype and device
        idx = (points.reshape(-1, 3) - lo) / self.pitch
        upper = torch.tensor(self.shape, dtype=points.dtype, device=points.device) - 1
        clamped = torch.minimum(idx.clamp(min=0.0), upper)
        # grid_sample reads (x, y, z) coordinates in [-1, 1] against a (D=z, H=y, W=x) volume
        coords = (2.0 * clamped / upper - 1.0).reshape(1, -1, 1, 1, 3)
        volume = values.permute(2, 1, 0)[None, None]
        d = F.grid_sample(volume, coords, mode="bilinear", padding_mode="border", align_corners=True).reshape(-1)
        outside = ((idx - clamped) * self.pitch).norm(dim=-1)
        return (d + outside).reshape(shape)
