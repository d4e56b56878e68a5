"""TOCH's object-centric correspondence field (pure geometry, numpy + open3d).

Per object surface point (object frame) and frame: a ray cast from the point along its normal
(along the flipped normal when the point is inside the hand) to the first hit on the (sealed)
hand mesh; rays that meet the object before the hand are dropped. Stored per point:

- ``mask``: a valid hit within ``max_dist`` (0/1);
- ``dist``: the ray length (m), negative when the point is inside the hand, so that the hit is
  ``point + dist * normal`` in both cases;
- ``corr``: the hit's position on the rest-pose hand template (barycentric on the hit face),
  normalized: ``(template point - centre) / scale`` (:func:`template_frame`).

Units: metres; the field of a point without a valid hit is all zeros.
"""

from __future__ import annotations

import numpy as np
import open3d as o3d
import trimesh
from scipy.spatial import cKDTree

FIELD_CHANNELS = 5   # mask, dist, corr x, y, z


def farthest_point_sampling(points: np.ndarray, n: int) -> np.ndarray:
    """Indices (min(n, N),) int64 of a farthest point sample of points (N,3), deterministic:
    starts at the point farthest from the centroid."""
    points = np.asarray(points, np.float64)
    n = min(int(n), len(points))
    chosen = np.empty(n, np.int64)
    d = np.linalg.norm(points - points.mean(0), axis=1)
    chosen[0] = int(np.argmax(d))
    d = np.linalg.norm(points - points[chosen[0]], axis=1)
    for k in range(1, n):
        chosen[k] = int(np.argmax(d))
        d = np.minimum(d, np.linalg.norm(points - points[chosen[k]], axis=1))
    return chosen


def template_frame(template: np.ndarray) -> tuple[np.ndarray, float]:
    """Normalization of the rest-pose template (V,3): its bounding-box centre (3,) and the
    largest vertex distance from it (m)."""
    template = np.asarray(template, np.float64)
    centre = (template.min(0) + template.max(0)) / 2
    return centre, float(np.linalg.norm(template - centre, axis=1).max())


def decimated_faces(template: np.ndarray, faces: np.ndarray, n_faces: int) -> np.ndarray:
    """A coarser triangulation (F',3) int64 of the template mesh (V,3), faces (F,3), in the
    template's own vertex ids: open3d's quadric decimation to about ``n_faces`` triangles, each
    new vertex snapped to its closest template vertex (so the coarse mesh is posed by the same
    skinning, and a hit's barycentric point lies within millimetres of the template's surface),
    degenerate triangles dropped. n_faces <= 0 or >= F: the faces unchanged. Deterministic."""
    template, faces = np.asarray(template, np.float64), np.asarray(faces, np.int64)
    if n_faces <= 0 or n_faces >= len(faces):
        return faces
    mesh = o3d.geometry.TriangleMesh(o3d.utility.Vector3dVector(template),
                                     o3d.utility.Vector3iVector(faces.astype(np.int32)))
    coarse = mesh.simplify_quadric_decimation(int(n_faces))
    _, ids = cKDTree(template).query(np.asarray(coarse.vertices))
    out = ids[np.asarray(coarse.triangles)].astype(np.int64)
    return out[(out[:, 0] != out[:, 1]) & (out[:, 1] != out[:, 2]) & (out[:, 0] != out[:, 2])]


def _scene(vertices: np.ndarray, faces: np.ndarray) -> o3d.t.geometry.RaycastingScene:
    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(o3d.core.Tensor(np.ascontiguousarray(vertices, np.float32)),
                        o3d.core.Tensor(np.ascontiguousarray(faces, np.uint32)))
    return scene


def _cast(scene, origins: np.ndarray, dirs: np.ndarray) -> dict[str, np.ndarray]:
    rays = np.concatenate([origins, dirs], -1).astype(np.float32).reshape(-1, 6)
    hit = scene.cast_rays(o3d.core.Tensor(rays))
    return {k: hit[k].numpy() for k in ("t_hit", "primitive_ids", "primitive_uvs", "primitive_normals")}


def _reachable(points: np.ndarray, radius: float, cell: float = 0.02):
    """A test (..., 3) -> (...) bool: True at least where a point is within ``radius`` of one
    of points (N,3) (a voxel grid of ``cell`` m marking the cells that may hold such a point)."""
    lo = points.min(0) - radius - cell
    shape = np.ceil((points.max(0) + radius + cell - lo) / cell).astype(np.int64) + 1
    centres = lo + cell * np.stack(np.meshgrid(*(np.arange(n) for n in shape), indexing="ij"), -1).reshape(-1, 3)
    d, _ = cKDTree(points).query(centres, distance_upper_bound=radius + cell * np.sqrt(3) / 2 + 1e-9)
    grid = np.isfinite(d).reshape(tuple(shape))

    def test(x: np.ndarray) -> np.ndarray:
        ijk = np.floor((x - lo) / cell + 0.5).astype(np.int64)
        inside = ((ijk >= 0) & (ijk < shape)).all(-1)
        ijk = np.where(inside[..., None], ijk, 0)
        return inside & grid[ijk[..., 0], ijk[..., 1], ijk[..., 2]]
    return test


def correspondence_field(object_mesh: trimesh.Trimesh | None, points: np.ndarray, normals: np.ndarray,
                         hand_vertices: np.ndarray, faces: np.ndarray, template: np.ndarray,
                         max_dist: float = 0.1, object_rot: np.ndarray | None = None,
                         object_transl: np.ndarray | None = None) -> np.ndarray:
    """The field of a hand moving around a static object.

    object_mesh: the object in its own frame (None: no occlusion test); points (P,3), normals
    (P,3) unit, the object's surface points in that frame; hand_vertices (T,V,3) the posed
    hand in the same frame; faces (F,3) its (closed, outward-wound) triangles; template (V,3)
    the rest-pose hand (faces may use a subset of its vertices, e.g. :func:`decimated_faces`;
    corr is normalized by the whole template's frame). With object_rot (T,3,3) and
    object_transl (T,3), hand_vertices are in the world and taken to the object's frame
    R^T (x - t) here (only the vertices the faces use). Returns (T,P,5) float32: mask, dist (m), normalized corr (3).

    All T hands go into one raycasting scene, laid out on a grid far enough apart that a
    ray's first hit on another frame's hand is never within reach (and is dropped anyway).
    """
    points = np.asarray(points, np.float64)
    normals = np.asarray(normals, np.float64)
    faces = np.asarray(faces, np.int64)
    used, faces = np.unique(faces, return_inverse=True)   # only the vertices the faces use
    faces = faces.reshape(-1, 3)
    hands = np.asarray(hand_vertices, np.float64)[:, used]
    if object_rot is not None:
        hands = np.einsum("tvi,tij->tvj", hands - np.asarray(object_transl, np.float64)[:, None],
                          np.asarray(object_rot, np.float64))
    template = np.asarray(template, np.float64)
    centre, scale = template_frame(template)   # of the whole template
    template = template[used]
    n_frames, n_points = len(hands), len(points)
    out = np.zeros((n_frames, n_points, FIELD_CHANNELS), np.float32)
    if n_frames == 0:
        return out
    # only triangles that a ray of length <= max_dist can reach (a vertex within max_dist
    # + 1 cm, the triangles' size, of a point); the frames' meshes concatenated
    near = _reachable(points, max_dist + 0.01)(hands)                           # (T,V)
    keep = near[:, faces].any(-1)                                               # (T,F)
    tri_frame, tri_face = np.nonzero(keep)
    if len(tri_frame) == 0:
        return out
    reach = max(float(np.abs(hands).max()), float(np.abs(points).max()))
    spacing = 4 * reach + 1.0
    side = int(np.ceil(n_frames ** (1 / 3)))
    k = np.arange(n_frames)
    offsets = spacing * np.stack([k % side, (k // side) % side, k // (side * side)], -1).astype(np.float64)
    offsets -= offsets.mean(0)   # keep coordinates small (float32 rays)
    scene = _scene((hands + offsets[:, None]).reshape(-1, 3), faces[tri_face] + (tri_frame * hands.shape[1])[:, None])
    tri_frame = np.append(tri_frame, -1)   # primitive id -> frame (-1: no hit, open3d's invalid id)

    origins = points[None] + offsets[:, None]                                   # (T,P,3)
    dirs = np.broadcast_to(normals, origins.shape)
    first = _cast(scene, origins, dirs)
    frame_of = np.repeat(k, n_points)
    def frame_of_hit(hit):
        prim = hit["primitive_ids"].astype(np.int64)
        return np.where(np.isfinite(hit["t_hit"]), tri_frame[np.minimum(prim, len(tri_frame) - 1)], -1)

    own = frame_of_hit(first) == frame_of
    inside = own & ((first["primitive_normals"] * dirs.reshape(-1, 3)).sum(-1) > 0)   # left the hand: inside

    hit = {key: v.copy() for key, v in first.items()}
    if inside.any():   # inside points: the ray along the flipped normal
        back = _cast(scene, origins.reshape(-1, 3)[inside], -dirs.reshape(-1, 3)[inside])
        for key in hit:
            hit[key][inside] = back[key]
    t = hit["t_hit"].astype(np.float64)
    prim = hit["primitive_ids"].astype(np.int64)
    valid = (frame_of_hit(hit) == frame_of) & (t <= max_dist)
    if object_mesh is not None and (valid & ~inside).any():   # outside points: does the object come first?
        sel = np.flatnonzero(valid & ~inside)
        src = np.broadcast_to(points[None], origins.shape).reshape(-1, 3)[sel]
        nrm = dirs.reshape(-1, 3)[sel]
        obj = _cast(_scene(object_mesh.vertices, object_mesh.faces), src + 1e-4 * nrm, nrm)["t_hit"]
        valid[sel[obj + 1e-4 < t[sel]]] = False
    idx = np.flatnonzero(valid)
    face = faces[tri_face[prim[idx]]]
    u, v = hit["primitive_uvs"][idx, 0].astype(np.float64), hit["primitive_uvs"][idx, 1].astype(np.float64)
    corr = ((1 - u - v)[:, None] * template[face[:, 0]] + u[:, None] * template[face[:, 1]]
            + v[:, None] * template[face[:, 2]])
    flat = out.reshape(-1, FIELD_CHANNELS)
    flat[idx, 0] = 1
    flat[idx, 1] = np.where(inside[idx], -t[idx], t[idx])
    flat[idx, 2:] = (corr - centre) / scale
    return out


def closest_template_faces(template: np.ndarray, faces: np.ndarray, corr: np.ndarray
                           ) -> tuple[np.ndarray, np.ndarray]:
    """Normalized corr points (M,3) projected onto the template mesh (V,3), faces (F,3):
    vertex ids (M,3) int64 of the closest face and barycentric weights (M,3) float64."""
    centre, scale = template_frame(template)
    scene = _scene(template, faces)
    q = np.asarray(corr, np.float64).reshape(-1, 3) * scale + centre
    res = scene.compute_closest_points(o3d.core.Tensor(q.astype(np.float32)))
    prim = res["primitive_ids"].numpy().astype(np.int64)
    uv = res["primitive_uvs"].numpy().astype(np.float64)
    bary = np.stack([1 - uv[:, 0] - uv[:, 1], uv[:, 0], uv[:, 1]], -1)
    return np.asarray(faces, np.int64)[prim], bary
