"""Ray-parity inside test on the triangles near the points (pipeline.evaluation.inside)."""

from __future__ import annotations

import numpy as np
import open3d as o3d
import torch
import trimesh

from pipeline.evaluation.inside import points_inside_mesh, triangle_bounds
from pipeline.evaluation.seal import seal_hand
from pipeline.hand.layer import HandModel


def test_ball_points_by_radius():
    """Points well inside / outside an icosphere (off the faceting shell) are classified by radius,
    including points on the mesh's symmetry axes, where axis rays would graze edges and vertices."""
    r = 0.03
    mesh = trimesh.creation.icosphere(3, r)
    rng = np.random.default_rng(0)
    dirs = rng.normal(size=(3000, 3))
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    radius = rng.uniform(0.0, 2 * r, len(dirs))
    radius = radius[np.abs(radius - r) > 0.002 * r + 0.0005]  # the mesh is within 0.3 mm of the ball
    points = dirs[:len(radius)] * radius[:, None]
    axis_points = np.array([[0, 0, 0], [0, 0, 0.5 * r], [0, 0, -1.5 * r], [0.5 * r, 0, 0], [0, -2 * r, 0]])
    points = np.concatenate([points, axis_points])
    expected = np.linalg.norm(points, axis=1) < r
    np.testing.assert_array_equal(points_inside_mesh(mesh.vertices, mesh.faces, points), expected)


def test_hand_agrees_with_full_scene_occupancy(open_hand):
    """On a posed, sealed hand: the same answers as open3d's occupancy on the whole hand, both for
    points spread over the hand's box and for a small cluster (where few triangles are used)."""
    model = HandModel(open_hand, dtype=torch.float64)
    with torch.no_grad():
        out = model(torch.zeros(1, 3, dtype=torch.float64), torch.as_tensor(open_hand.hands_mean * 0.8)[None])
    v, f = seal_hand(out.vertices[0].numpy(), model.faces.numpy())
    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(o3d.core.Tensor(v.astype(np.float32)), o3d.core.Tensor(f.astype(np.uint32)))
    rng = np.random.default_rng(1)
    spread = rng.uniform(v.min(0), v.max(0), (4000, 3))
    cluster = v[rng.integers(len(v))] + rng.normal(0, 0.004, (400, 3))
    for points in (spread, cluster):
        ref = scene.compute_occupancy(o3d.core.Tensor(points.astype(np.float32)), nsamples=5).numpy() > 0.5
        assert 0.05 < ref.mean() < 0.95  # both kinds of point are present
        np.testing.assert_array_equal(points_inside_mesh(v, f, points, triangle_bounds(v, f)), ref)


def test_points_outside_the_mesh_box_and_empty_input():
    box = trimesh.creation.box((0.02, 0.02, 0.02))
    far = np.array([[0.5, 0.0, 0.0], [0.0, -0.3, 0.2]])
    assert not points_inside_mesh(box.vertices, box.faces, far).any()
    assert points_inside_mesh(box.vertices, box.faces, np.zeros((0, 3))).shape == (0,)
    # an axis-aligned box with points level with its faces' edges, inside and out
    grid = np.stack(np.meshgrid(*[np.linspace(-0.015, 0.015, 7)] * 3, indexing="ij"), -1).reshape(-1, 3)
    keep = np.all(np.abs(np.abs(grid) - 0.01) > 1e-4, axis=1)  # off the faces themselves
    grid = grid[keep]
    np.testing.assert_array_equal(points_inside_mesh(box.vertices, box.faces, grid), np.all(np.abs(grid) < 0.01, axis=1))


def _ray_hits(origins: np.ndarray, direction: np.ndarray, tri: np.ndarray) -> np.ndarray:
    """(N,F) bool: ray origin + t direction (t > 0) crosses triangle (F,3,3) (Moller-Trumbore)."""
    e1, e2 = tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]
    p = np.cross(direction, e2)
    det = np.einsum("fi,fi->f", e1, p)
    ok = np.abs(det) > 1e-18
    inv = np.where(ok, 1.0 / np.where(ok, det, 1.0), 0.0)
    s = origins[:, None] - tri[None, :, 0]
    u = np.einsum("nfi,fi->nf", s, p) * inv
    q = np.cross(s, e1[None])
    w = np.einsum("i,nfi->nf", direction, q) * inv
    t = np.einsum("fi,nfi->nf", e2, q) * inv
    return ok & (u >= 0) & (w >= 0) & (u + w <= 1) & (t > 0)


def test_every_triangle_a_ray_crosses_is_kept(open_hand):
    """The triangle cut keeps every triangle any of the three rays of any point crosses
    (so the crossing counts are the whole mesh's), checked by brute force over all triangles."""
    from pipeline.evaluation.inside import _axis_candidates, ray_directions

    model = HandModel(open_hand, dtype=torch.float64)
    with torch.no_grad():
        out = model(torch.zeros(1, 3, dtype=torch.float64), torch.as_tensor(open_hand.hands_mean)[None])
    v, f = seal_hand(out.vertices[0].numpy(), model.faces.numpy())
    tri = v[f]
    lo, hi = triangle_bounds(v, f)
    rng = np.random.default_rng(2)
    checked = 0
    # clusters, and single points (whose box has no width: only the drift margin lets in
    # the triangles a tilted ray reaches off the point's own lateral coordinates)
    groups = [c + rng.normal(0, 0.003, (20, 3)) for c in v[rng.choice(len(v), 6, replace=False)]]
    groups += [c[None] + rng.normal(0, 0.003, 3) for c in v[rng.choice(len(v), 150, replace=False)]]
    for points in groups:
        axis, sign, kept = _axis_candidates(lo, hi, v.min(0), v.max(0), points.min(0), points.max(0))
        assert len(kept) < len(f) / 4  # the cut is worth making
        for d in ray_directions(axis, sign):
            crossed = np.flatnonzero(_ray_hits(points, d, tri).any(0))
            assert np.isin(crossed, kept).all()
            checked += len(crossed)
    assert checked > 0
