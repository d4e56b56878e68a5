"""The open hand's surface: a signed distance field of the anatomy, meshed and decimated.

The hand is an implicit surface -- a rounded palm slab with soft-tissue blobs, smoothly
blended with tapered capsule chains for the digits (digits are not blended with each
other, so they stay separate). Marching cubes turns the zero level set into a closed,
watertight, non-self-intersecting mesh (sealed at the wrist). All distances in metres;
points are ``(N,3)``.
"""

from __future__ import annotations

import numpy as np
import open3d as o3d
from skimage.measure import marching_cubes

from pipeline.hand.open_hand.design import Digit, PalmDesign

PALM_BLEND = 0.010
FINGER_BLEND = 0.008
THUMB_BLEND = 0.016


def smooth_min(a: np.ndarray, b: np.ndarray, k: float) -> np.ndarray:
    """Polynomial smooth minimum of two distance fields (blend radius k)."""
    h = np.maximum(k - np.abs(a - b), 0.0) / k
    return np.minimum(a, b) - h * h * k * 0.25


def polygon_sdf(p: np.ndarray, poly: np.ndarray) -> np.ndarray:
    """Signed distance (negative inside) of 2-D points p (N,2) to a closed polygon (P,2)."""
    a = poly
    b = np.roll(poly, -1, axis=0)
    e = b - a                                                # (P,2)
    w = p[:, None, :] - a[None]                              # (N,P,2)
    t = np.clip((w * e).sum(-1) / (e * e).sum(-1), 0.0, 1.0)
    dist = np.linalg.norm(w - t[..., None] * e, axis=-1).min(axis=1)
    # even-odd crossing test for the sign
    py = p[:, None, 1]
    crosses = ((a[None, :, 1] > py) != (b[None, :, 1] > py)) & (
        p[:, None, 0] < (b[:, 0] - a[:, 0]) * (py - a[:, 1]) / (b[:, 1] - a[:, 1] + 1e-300) + a[:, 0])
    inside = crosses.sum(axis=1) % 2 == 1
    return np.where(inside, -dist, dist)


def rounded_slab_sdf(p: np.ndarray, outline: np.ndarray, half_thickness: float, rounding: float) -> np.ndarray:
    """The polygon (in x, z) extruded over |y| <= half_thickness, edges rounded by ``rounding``."""
    d2 = polygon_sdf(p[:, [0, 2]], outline) + rounding
    dy = np.abs(p[:, 1]) - (half_thickness - rounding)
    outside = np.hypot(np.maximum(d2, 0.0), np.maximum(dy, 0.0))
    return np.minimum(np.maximum(d2, dy), 0.0) + outside - rounding


def ellipsoid_sdf(p: np.ndarray, centre: np.ndarray, radii: np.ndarray) -> np.ndarray:
    """Approximate signed distance to an axis-aligned ellipsoid (exact on the surface)."""
    q = p - centre
    k0 = np.linalg.norm(q / radii, axis=1)
    k1 = np.linalg.norm(q / (radii * radii), axis=1)
    return k0 * (k0 - 1.0) / np.maximum(k1, 1e-12)


def tapered_capsule_sdf(p: np.ndarray, a: np.ndarray, b: np.ndarray, ra: float, rb: float) -> np.ndarray:
    """Distance to a capsule from a (radius ra) to b (radius rb), radius linear along the axis."""
    ab = b - a
    t = np.clip(((p - a) @ ab) / (ab @ ab), 0.0, 1.0)
    return np.linalg.norm(p - (a + t[:, None] * ab), axis=1) - (ra + t * (rb - ra))


def palm_sdf(p: np.ndarray, palm: PalmDesign) -> np.ndarray:
    d = rounded_slab_sdf(p, palm.outline, palm.half_thickness, palm.rounding)
    for centre, radii in palm.blobs:
        d = smooth_min(d, ellipsoid_sdf(p, centre, radii), PALM_BLEND)
    return d


def digit_segment_sdfs(p: np.ndarray, digit: Digit) -> np.ndarray:
    """(3,N): distance to each of the digit's three bone capsules."""
    ends = digit.capsule_ends()
    return np.stack([tapered_capsule_sdf(p, ends[i], ends[i + 1], digit.radii[i], digit.radii[i + 1])
                     for i in range(3)])


def hand_sdf(p: np.ndarray, palm: PalmDesign, digits: dict[str, Digit]) -> np.ndarray:
    """Signed distance field of the whole hand (negative inside), (N,3) -> (N,)."""
    base = palm_sdf(p, palm)
    total = base
    for name, digit in digits.items():
        blend = THUMB_BLEND if name == "thumb" else FINGER_BLEND
        total = np.minimum(total, smooth_min(base, digit_segment_sdfs(p, digit).min(axis=0), blend))
    return total


def mesh_hand_surface(palm: PalmDesign, digits: dict[str, Digit], pitch: float,
                      relax_iterations: int) -> tuple[np.ndarray, np.ndarray]:
    """Mesh the zero level set with marching cubes, then even out the triangles.

    The grid ``pitch`` sets the vertex count (5 mm gives about 2300 vertices, MANO-like
    edge lengths); tangential relaxation with reprojection then puts every vertex back on
    the exact level set. Returns (vertices (V,3) float64, faces (F,3) int64), outward-facing,
    closed. Raises RuntimeError if the result is not a watertight, self-intersection-free
    sphere-topology surface (fingers fused by a too coarse pitch).
    """
    pts = np.concatenate([d.joint_positions() for d in digits.values()] + [
        np.c_[palm.outline[:, 0], np.zeros(len(palm.outline)), palm.outline[:, 1]]])
    lo = pts.min(axis=0) - 0.03
    hi = pts.max(axis=0) + 0.03
    axes = [np.arange(lo[i], hi[i] + pitch, pitch) for i in range(3)]
    grid = np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, 3)
    volume = hand_sdf(grid, palm, digits).reshape(len(axes[0]), len(axes[1]), len(axes[2]))
    verts, faces, _, _ = marching_cubes(volume, level=0.0, spacing=(pitch, pitch, pitch))
    mesh = o3d.geometry.TriangleMesh(o3d.utility.Vector3dVector(verts.astype(np.float64) + lo),
                                     o3d.utility.Vector3iVector(faces.astype(np.int32)))
    mesh.remove_duplicated_vertices()
    mesh.remove_degenerate_triangles()
    mesh.remove_unreferenced_vertices()
    v = np.asarray(mesh.vertices, dtype=np.float64)
    f = np.asarray(mesh.triangles, dtype=np.int64)
    if _signed_volume(v, f) < 0:
        f = f[:, ::-1].copy()
    v = relax_onto_surface(v, f, lambda p: hand_sdf(p, palm, digits), relax_iterations)
    check_closed_surface(v, f)
    return v, f


def check_closed_surface(v: np.ndarray, f: np.ndarray) -> None:
    """Raise RuntimeError unless (v, f) is watertight, manifold, genus 0 and not self-intersecting."""
    mesh = o3d.geometry.TriangleMesh(o3d.utility.Vector3dVector(v), o3d.utility.Vector3iVector(f.astype(np.int32)))
    euler = len(v) - len(np.unique(np.sort(np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]]), 1), axis=0)) + len(f)
    problems = [name for name, ok in (
        ("not watertight", mesh.is_watertight()), ("not vertex-manifold", mesh.is_vertex_manifold()),
        ("self-intersecting", not mesh.is_self_intersecting()), (f"Euler characteristic {euler} != 2", euler == 2),
    ) if not ok]
    if problems:
        raise RuntimeError("open hand surface is " + ", ".join(problems))


def relax_onto_surface(v: np.ndarray, f: np.ndarray, field, iterations: int,
                       step: float = 0.5) -> np.ndarray:
    """Even out vertex spacing: move each vertex toward its neighbours' centroid within the
    tangent plane, then project it back onto the zero level set of ``field`` ((N,3)->(N,))."""
    n = len(v)
    edges = np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]])
    degree = np.bincount(edges[:, 0], minlength=n).astype(np.float64)
    for _ in range(iterations):
        centroid = np.zeros_like(v)
        np.add.at(centroid, edges[:, 0], v[edges[:, 1]])
        centroid /= degree[:, None]
        normal = _vertex_normals(v, f)
        delta = centroid - v
        delta -= (delta * normal).sum(1, keepdims=True) * normal
        v = v + step * delta
        v = _project(v, field)
    return v


def _project(p: np.ndarray, field, h: float = 1e-5, steps: int = 3) -> np.ndarray:
    """Newton steps along the field's gradient onto its zero level set."""
    for _ in range(steps):
        d = field(p)
        grad = np.stack([(field(p + h * e) - field(p - h * e)) / (2 * h) for e in np.eye(3)], 1)
        g2 = np.maximum((grad * grad).sum(1, keepdims=True), 1e-12)
        p = p - d[:, None] * grad / g2
    return p


def _vertex_normals(v: np.ndarray, f: np.ndarray) -> np.ndarray:
    fn = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])
    vn = np.zeros_like(v)
    for j in range(3):
        np.add.at(vn, f[:, j], fn)
    return vn / (np.linalg.norm(vn, axis=1, keepdims=True) + 1e-12)


def _signed_volume(v: np.ndarray, f: np.ndarray) -> float:
    a, b, c = v[f[:, 0]], v[f[:, 1]], v[f[:, 2]]
    return float(np.einsum("ij,ij->i", a, np.cross(b, c)).sum() / 6.0)
