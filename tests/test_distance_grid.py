"""The torch signed-distance grid against analytic distances and the exact open3d field."""

from __future__ import annotations

import numpy as np
import pytest
import torch
import trimesh

from pipeline.geometry.distance_grid import DistanceGrid
from pipeline.geometry.object_field import ObjectField


def _plane(points: np.ndarray) -> np.ndarray:
    """Signed distance to the half-space z <= 0.01 (inside negative)."""
    return points[:, 2] - 0.01


def _ball(points: np.ndarray, radius: float = 0.05) -> np.ndarray:
    return np.linalg.norm(points, axis=1) - radius


def _random_points(n: int, lo: float, hi: float, seed: int = 0) -> torch.Tensor:
    return torch.as_tensor(np.random.default_rng(seed).uniform(lo, hi, (n, 3)), dtype=torch.float64)


def test_a_plane_is_exact_inside_and_beyond_the_lattice():
    grid = DistanceGrid.sample(_plane, np.full(3, -0.03), np.full(3, 0.03), 0.002, torch.float64)
    inner = _random_points(500, -0.029, 0.029)
    assert torch.allclose(grid(inner), inner[:, 2] - 0.01, atol=1e-12)
    # straight above the lattice the added distance to it continues the plane's distance
    above = torch.tensor([[0.005, -0.01, 0.08], [0.0, 0.0, 0.2]], dtype=torch.float64)
    assert torch.allclose(grid(above), above[:, 2] - 0.01, atol=1e-12)


def test_the_gradient_is_the_surface_normal():
    grid = DistanceGrid.sample(_plane, np.full(3, -0.03), np.full(3, 0.03), 0.002, torch.float64)
    pts = _random_points(50, -0.025, 0.025, seed=1).requires_grad_(True)
    grid(pts).sum().backward()
    assert torch.allclose(pts.grad, torch.tensor([0.0, 0.0, 1.0], dtype=torch.float64).expand(50, 3), atol=1e-9)

    ball = DistanceGrid.sample(_ball, np.full(3, -0.07), np.full(3, 0.07), 0.002, torch.float64)
    pts = _random_points(400, -0.06, 0.06, seed=2)
    pts = pts[(pts.norm(dim=1) > 0.03) & (pts.norm(dim=1) < 0.06)].requires_grad_(True)
    ball(pts).sum().backward()
    cosine = (pts.grad * pts.detach()).sum(1) / (pts.grad.norm(dim=1) * pts.detach().norm(dim=1))
    assert cosine.min() > 0.995, cosine.min()


def test_a_ball_is_within_the_interpolation_bound():
    pitch = 0.002
    ball = DistanceGrid.sample(_ball, np.full(3, -0.07), np.full(3, 0.07), pitch, torch.float64)
    pts = _random_points(2000, -0.065, 0.065, seed=3)
    err = (ball(pts) - torch.as_tensor(_ball(pts.numpy()))).abs()
    # trilinear interpolation of |p| - r: off by about pitch^2 / |p| away from the centre
    far = pts.norm(dim=1) > 0.02
    assert err[far].max() < 3 * pitch**2 / 0.02, err[far].max()
    assert err.max() <= np.sqrt(3) * pitch


def test_a_mesh_grid_matches_the_exact_field():
    box = trimesh.creation.box((0.06, 0.04, 0.02))
    field = ObjectField(box)
    pitch = 0.002
    grid = DistanceGrid.sample(field.signed_distance, box.bounds[0] - 0.01, box.bounds[1] + 0.01, pitch)
    assert grid.values.dtype == torch.float32
    pts = np.random.default_rng(4).uniform(box.bounds[0] - 0.008, box.bounds[1] + 0.008, (3000, 3))
    exact = field.signed_distance(pts)
    got = grid(torch.as_tensor(pts, dtype=torch.float32)).double().numpy()
    assert np.abs(got - exact).max() <= np.sqrt(3) * pitch
    # the sign is right wherever the point is not within a lattice cell of the surface
    clear = np.abs(exact) > np.sqrt(3) * pitch
    assert np.all(np.sign(got[clear]) == np.sign(exact[clear]))
    assert (exact < 0).sum() > 100  # the sample has points inside


def test_a_nonpositive_pitch_is_refused():
    with pytest.raises(ValueError, match="pitch"):
        DistanceGrid.sample(_plane, np.zeros(3), np.ones(3) * 0.01, 0.0)
