"""Signed distance to an object surface on open3d's RaycastingScene.

Watertight meshes use the scene's signed distance (inside negative). For meshes that are
not watertight the inside test is unreliable, so the sign comes from the surface normal at
the closest point: ``sign((p - closest) . n)`` on the unsigned distance, with ``n`` the
vertex normals interpolated barycentrically there. (The closest triangle's own normal gives
the wrong sign off edges and rims, where the closest point is shared by triangles facing
different ways: points centimetres outside a bowl's rim came out "inside".)
"""

from __future__ import annotations

import numpy as np
import open3d as o3d
import trimesh
from scipy.ndimage import map_coordinates

from pipeline.geometry.mirror import MIRROR


class ObjectField:
    """Exact queries against one object's triangle mesh in its own frame (metres): closest
    surface points, signed distance, inside -- the one wrapper of a mesh for distances
    (:class:`pipeline.geometry.sensors.ObjectPoints` queries a point *sample* instead).

    ``signed_distance`` is exact (about 2 us a point). With ``grid_pitch`` set, a signed
    distance grid over the object's bounds plus ``grid_margin`` is sampled once and
    ``fast_signed_distance`` interpolates it trilinearly (exact on flat regions, ~0.1 mm
    off on curved ones at 2.5 mm pitch; beyond the grid it adds the distance to the grid).
    ``mirrored()`` answers for the mesh mirrored by x -> -x, sharing the scene.
    """

    def __init__(self, mesh: trimesh.Trimesh, watertight: bool | None = None,
                 grid_pitch: float | None = None, grid_margin: float = 0.04) -> None:
        if len(mesh.faces) == 0:
            raise ValueError("object mesh has no faces")
        self.watertight = bool(mesh.is_watertight) if watertight is None else watertight
        self._scene = o3d.t.geometry.RaycastingScene()
        legacy = o3d.geometry.TriangleMesh(o3d.utility.Vector3dVector(np.asarray(mesh.vertices, np.float64)),
                                           o3d.utility.Vector3iVector(np.asarray(mesh.faces, np.int32)))
        self._scene.add_triangles(o3d.t.geometry.TriangleMesh.from_legacy(legacy))
        self._faces = np.asarray(mesh.faces)
        self._vertex_normals = np.asarray(mesh.vertex_normals, dtype=np.float64)
        self._grid = None
        self._mirror = False
        if grid_pitch is not None:
            lo = mesh.bounds[0] - grid_margin
            shape = np.ceil((mesh.bounds[1] + grid_margin - lo) / grid_pitch).astype(int) + 1
            axes = [lo[i] + grid_pitch * np.arange(shape[i]) for i in range(3)]
            pts = np.stack(np.meshgrid(*axes, indexing="ij"), -1)
            self._grid = (lo, grid_pitch, self.signed_distance(pts))

    def mirrored(self) -> "ObjectField":
        """The field of the object mirrored by x -> -x, sharing this one's scene and grid."""
        twin = object.__new__(ObjectField)
        twin.__dict__.update(self.__dict__)
        twin._mirror = not self._mirror
        return twin

    def _frame(self, points: np.ndarray) -> np.ndarray:
        return points * MIRROR if self._mirror else points

    def closest_points(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """points (Q,3) -> the closest surface points (Q,3) float64 and their distances (Q,) m
        (queried in float32, as the scene stores the mesh)."""
        res = self._scene.compute_closest_points(o3d.core.Tensor(np.asarray(self._frame(points), np.float32)))
        closest = self._frame(res["points"].numpy().astype(np.float64))
        return closest, np.linalg.norm(closest - points, axis=1)

    def fast_signed_distance(self, points: np.ndarray) -> np.ndarray:
        """Like :meth:`signed_distance`, from the precomputed grid when there is one."""
        if self._grid is None:
            return self.signed_distance(points)
        points = self._frame(points)
        lo, pitch, values = self._grid
        flat = points.reshape(-1, 3)
        idx = (flat - lo) / pitch
        upper = np.asarray(values.shape) - 1
        clamped = np.clip(idx, 0, upper)
        d = map_coordinates(values, clamped.T, order=1, mode="nearest")
        d = d + np.linalg.norm((idx - clamped) * pitch, axis=1)
        return d.reshape(points.shape[:-1])

    def inside(self, points: np.ndarray) -> np.ndarray:
        """(...,3) points -> (...) bool, True inside the object. Watertight: ray-parity
        occupancy (majority of 3 rays, ~10x faster than the signed distance); otherwise the
        sign of :meth:`signed_distance`."""
        if not self.watertight:
            return self.signed_distance(points) < 0
        pts = np.ascontiguousarray(self._frame(points).reshape(-1, 3), dtype=np.float32)
        occ = self._scene.compute_occupancy(o3d.core.Tensor(pts), nsamples=3).numpy()
        return occ.reshape(points.shape[:-1]) > 0.5

    def signed_distance(self, points: np.ndarray) -> np.ndarray:
        """(...,3) points -> (...) signed distance in metres (negative inside)."""
        pts = np.ascontiguousarray(self._frame(points).reshape(-1, 3), dtype=np.float32)
        query = o3d.core.Tensor(pts)
        if self.watertight:
            d = self._scene.compute_signed_distance(query, nsamples=3).numpy()  # majority of 3 rays: robust sign
        else:
            closest = self._scene.compute_closest_points(query)
            delta = pts - closest["points"].numpy()
            dist = np.linalg.norm(delta, axis=1)
            uv = closest["primitive_uvs"].numpy().astype(np.float64)  # closest = (1-u-v) v0 + u v1 + v v2
            corners = self._vertex_normals[self._faces[closest["primitive_ids"].numpy()]]  # (N,3,3)
            normal = np.einsum("ki,kij->kj", np.c_[1.0 - uv.sum(1), uv], corners)
            side = np.einsum("ij,ij->i", delta, normal)
            d = np.where(side < 0, -dist, dist)
        return d.reshape(points.shape[:-1]).astype(np.float64)
