"""Inside test of points against a closed triangle mesh that changes every frame (a posed hand).

Building a ray-casting BVH over the whole hand costs ~0.5 us a triangle (2-3 ms for a
4.6k-face hand), more than everything else a frame needs. The points asked about in the
metrics sit in a small region (where hand and object overlap), so the parity rays are cast
along one axis-near direction and only the triangles those rays can reach enter the scene:
a triangle can be hit by a ray leaving a point in direction ``d = s e_a + tilt u`` only if its
bounding box reaches the points' box in the two lateral axes (widened by the ray's lateral
drift across the mesh) and lies ahead of them along ``a``. Of the six axis directions the one
keeping the fewest triangles is used. Every triangle a ray can hit is kept, so the crossing
counts equal those against the full mesh.
"""

from __future__ import annotations

import numpy as np
import open3d as o3d

# lateral components of the three parity rays (per unit travel along the chosen axis): a
# ray that grazes an edge or a vertex can miscount, so each point takes the majority of three
# rays in different directions (irregular angles, so no lattice or mesh symmetry lines them up)
_TILT = 0.05
_TILT_ANGLES = (0.37, 2.51, 4.43)


def _axis_candidates(tri_lo: np.ndarray, tri_hi: np.ndarray, mesh_lo: np.ndarray, mesh_hi: np.ndarray,
                     p_lo: np.ndarray, p_hi: np.ndarray) -> tuple[int, float, np.ndarray]:
    """(axis, sign, triangle ids) of the ray direction keeping the fewest triangles."""
    best = None
    for axis in range(3):
        lateral = [b for b in range(3) if b != axis]
        for sign in (1.0, -1.0):
            travel = max(mesh_hi[axis] - p_lo[axis], 0.0) if sign > 0 else max(p_hi[axis] - mesh_lo[axis], 0.0)
            drift = _TILT * travel * (1.0 + 1e-6) + 1e-9
            keep = np.all((tri_hi[:, lateral] >= p_lo[lateral] - drift) & (tri_lo[:, lateral] <= p_hi[lateral] + drift), 1)
            keep &= (tri_hi[:, axis] >= p_lo[axis]) if sign > 0 else (tri_lo[:, axis] <= p_hi[axis])
            count = int(keep.sum())
            if best is None or count < best[0]:
                best = (count, axis, sign, keep)
    _, axis, sign, keep = best
    return axis, sign, np.flatnonzero(keep)


def ray_directions(axis: int, sign: float) -> np.ndarray:
    """The three parity ray directions (3,3) (rows, not unit: 1 along ``axis`` times
    ``sign``, ``_TILT`` across it) used when rays are cast along that axis."""
    lateral = [b for b in range(3) if b != axis]
    d = np.zeros((len(_TILT_ANGLES), 3))
    d[:, axis] = sign
    d[:, lateral] = _TILT * np.stack([np.cos(_TILT_ANGLES), np.sin(_TILT_ANGLES)], 1)
    return d


def triangle_bounds(vertices: np.ndarray, faces: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Axis-aligned boxes of a mesh's triangles: vertices (V,3), faces (F,3) -> (lo (F,3), hi (F,3))."""
    a, b, c = vertices[faces[:, 0]], vertices[faces[:, 1]], vertices[faces[:, 2]]
    return np.minimum(np.minimum(a, b), c), np.maximum(np.maximum(a, b), c)


def points_inside_mesh(vertices: np.ndarray, faces: np.ndarray, points: np.ndarray,
                       bounds: tuple[np.ndarray, np.ndarray] | None = None) -> np.ndarray:
    """Which points lie inside a closed, consistently wound triangle mesh (ray parity).

    vertices (V,3) metres; faces (F,3) vertex ids; points (N,3) metres in the same frame;
    bounds: :func:`triangle_bounds` of the mesh when the caller has them. Returns (N,) bool:
    for each point the majority over three rays of "odd number of crossings". Cost grows
    with the number of triangles near the points' region, not with F.
    """
    points = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    if len(points) == 0 or len(faces) == 0:
        return np.zeros(len(points), bool)
    tri_lo, tri_hi = triangle_bounds(vertices, faces) if bounds is None else bounds
    axis, sign, ids = _axis_candidates(tri_lo, tri_hi, vertices.min(0), vertices.max(0), points.min(0), points.max(0))
    if len(ids) == 0:
        return np.zeros(len(points), bool)
    used, local = np.unique(faces[ids], return_inverse=True)
    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(o3d.core.Tensor(np.ascontiguousarray(vertices[used], dtype=np.float32)),
                        o3d.core.Tensor(np.ascontiguousarray(local.reshape(-1, 3), dtype=np.uint32)))
    rays = np.empty((len(_TILT_ANGLES), len(points), 6), np.float32)
    rays[:, :, :3] = points
    rays[:, :, 3:] = ray_directions(axis, sign)[:, None]
    hits = scene.count_intersections(o3d.core.Tensor(rays.reshape(-1, 6))).numpy().reshape(len(_TILT_ANGLES), -1)
    return (hits % 2 == 1).sum(0) >= 2
