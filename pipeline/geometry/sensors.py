"""The paper's two virtual sensors, as queries on an object's dense surface sample.

Each object is indexed once, in its own frame, by an open3d KD-tree
(``open3d.core.nns.NearestNeighborSearch``: on the CPU its radius and k-NN searches run on
nanoflann's KD-tree). A frame's query is moved into the object's frame instead of moving
the object, and a sensor returns *indices* into the sample, which is exact and compact:
coordinates are rebuilt on load with :func:`points_in_frame`.

- Cube sensor: a cube of side ``side`` attached to the wrist (its centre ``center`` given in
  the wrist's canonical frame); ``n_points`` samples of the object surface inside it. Where
  the crop is empty, or the wrist is farther than ``max_wrist_distance`` from the object,
  the frame is invalid (mask False; the model sees zeros).
- Sphere sensor: per joint, up to ``k`` surface points within ``radius`` of the joint -- a
  seeded random subset of those inside, not the nearest k -- with a count per joint.

Conventions: metres; rotations (3,3) map local to world (column vectors); a point p of the
object at frame t is at ``R_o[t] @ p + t_o[t]`` in the world; the wrist frame of frame t is
``(R_w[t], w[t])``, so a world point x has wrist coordinates ``R_w[t].T @ (x - w[t])``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import open3d.core as o3c

from pipeline.geometry.mirror import MIRROR
from pipeline.geometry.object_frame import to_object_frame


class ObjectPoints:
    """An object's dense surface sample (N,3) with unit normals (N,3), in its own frame,
    indexed (KD-tree) for radius and nearest-point queries: what the two sensors read, by
    index into the sample (:class:`pipeline.geometry.object_field.ObjectField` answers exact
    queries on the mesh itself). ``mirrored()`` gives the sample of the object mirrored by
    x -> -x (the same index order)."""

    def __init__(self, points: np.ndarray, normals: np.ndarray) -> None:
        points = np.asarray(points, dtype=np.float64)
        normals = np.asarray(normals, dtype=np.float64)
        if points.ndim != 2 or points.shape[1] != 3 or points.shape != normals.shape or len(points) == 0:
            raise ValueError(f"object sample must be (N,3) points and normals with N > 0, got "
                             f"{points.shape} and {normals.shape}")
        if not (np.isfinite(points).all() and np.isfinite(normals).all()):
            raise ValueError("object sample contains NaN or infinite values")
        self.points = points
        self.normals = normals
        self.points_t = np.ascontiguousarray(points.T)        # (3,N): fast per-frame box tests
        self._nns = o3c.nns.NearestNeighborSearch(o3c.Tensor(points))
        self._nns.knn_index()
        self._nns.fixed_radius_index()

    def __len__(self) -> int:
        return len(self.points)

    @property
    def radius(self) -> float:
        """Largest distance of a sample point from the sample's bounding-box centre (m)."""
        centre = (self.points.min(0) + self.points.max(0)) / 2
        return float(np.linalg.norm(self.points - centre, axis=1).max())

    def mirrored(self) -> "ObjectPoints":
        return ObjectPoints(self.points * MIRROR, self.normals * MIRROR)

    def nearest(self, queries: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """queries (Q,3) -> index (Q,) int64 of the nearest sample point and its distance (Q,)."""
        q = np.ascontiguousarray(queries, dtype=np.float64).reshape(-1, 3)
        idx, d2 = self._nns.knn_search(o3c.Tensor(q), 1)
        return idx.numpy()[:, 0].astype(np.int64), np.sqrt(d2.numpy()[:, 0])

    def within(self, queries: np.ndarray, radius: float) -> tuple[np.ndarray, np.ndarray]:
        """Every sample point within ``radius`` of each query (Q,3): flat indices (M,) int64
        and the query each belongs to (M,) int64, grouped by query (order within a group is
        the KD-tree's)."""
        q = np.ascontiguousarray(queries, dtype=np.float64).reshape(-1, 3)
        if len(q) == 0:
            return np.zeros(0, np.int64), np.zeros(0, np.int64)
        idx, _, splits = self._nns.fixed_radius_search(o3c.Tensor(q), float(radius), sort=False)
        splits = splits.numpy().astype(np.int64)
        owner = np.repeat(np.arange(len(q)), np.diff(splits))
        return idx.numpy().astype(np.int64), owner


@dataclass(frozen=True)
class CubeSpec:
    """side (m); center (3,) in the wrist's canonical frame (m); n_points per frame;
    max_wrist_distance (m) beyond which the frame is invalid."""

    side: float = 0.18
    center: tuple[float, float, float] = (0.0, 0.0, 0.0)
    n_points: int = 2000
    max_wrist_distance: float = 0.2


def cube_sensor(obj: ObjectPoints, wrist_pos: np.ndarray, wrist_rot: np.ndarray, object_rot: np.ndarray,
                object_transl: np.ndarray, spec: CubeSpec, rng: np.random.Generator
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Cube crops of T frames.

    wrist_pos (T,3), wrist_rot (T,3,3) world; object_rot (T,3,3), object_transl (T,3).
    Returns indices (T, n_points) int64 into the sample (0 where invalid), valid (T,) bool,
    inside (T,) int64 = how many sample points the cube held. Valid frames with fewer than
    n_points inside take all of them, then random repeats (an area-uniform sample of the
    crop either way, since the dense sample is area-uniform).

    The wrist's distance comes from the KD-tree's nearest neighbour; the crop's candidates
    from a radius search around the cube's centre (its circumscribed ball) when the object
    is larger than that ball, otherwise every sample point; the exact box test is done in
    the wrist frame on the candidates only.
    """
    t = len(wrist_pos)
    w_obj = to_object_frame(wrist_pos, object_rot, object_transl)                 # (T,3)
    r_wo = np.einsum("tji,tjk->tik", object_rot, wrist_rot)                      # wrist -> object
    centre = w_obj + r_wo @ np.asarray(spec.center, dtype=np.float64)
    _, wrist_dist = obj.nearest(w_obj)
    valid = wrist_dist <= spec.max_wrist_distance
    half_diagonal = spec.side * np.sqrt(3.0) / 2.0
    frames = np.flatnonzero(valid)
    search = obj.radius > half_diagonal
    if search:
        idx, owner = obj.within(centre[frames], half_diagonal + 1e-9)
        bounds = np.searchsorted(owner, np.arange(len(frames) + 1))
    out = np.zeros((t, spec.n_points), dtype=np.int64)
    inside = np.zeros(t, dtype=np.int64)
    lo = (np.asarray(spec.center) - spec.side / 2.0)[:, None]
    hi = (np.asarray(spec.center) + spec.side / 2.0)[:, None]
    for q, f in enumerate(frames):
        rt = r_wo[f].T
        if search:
            cand = idx[bounds[q]: bounds[q + 1]]
            local = rt @ obj.points_t[:, cand] - (rt @ w_obj[f])[:, None]         # (3,m) wrist coordinates
            members = cand[((local >= lo) & (local <= hi)).all(0)]
        else:
            local = rt @ obj.points_t - (rt @ w_obj[f])[:, None]
            members = np.flatnonzero(((local >= lo) & (local <= hi)).all(0))
        inside[f] = len(members)
        if len(members):
            out[f] = _choose(members, spec.n_points, rng)
    valid &= inside > 0
    return out, valid, inside


def _choose(members: np.ndarray, n: int, rng: np.random.Generator) -> np.ndarray:
    if len(members) > n:
        return members[np.argpartition(rng.random(len(members)), n - 1)[:n]]
    if len(members) == n:
        return members
    extra = members[rng.integers(0, len(members), n - len(members))]
    return np.concatenate([members, extra])


def sphere_sensor(obj: ObjectPoints, joints_obj: np.ndarray, radius: float, k: int,
                  rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Per-joint point sets.

    joints_obj (T,J,3): joints in the object's frame. Returns indices (T,J,k) int64 (−1 =
    padding) and counts (T,J) int64 (≤ k): a random subset of the sample points within
    ``radius`` of each joint (all of them when there are at most k). ``radius`` 0 gives empty
    sets everywhere.
    """
    t, j = joints_obj.shape[:2]
    out = np.full((t, j, k), -1, dtype=np.int64)
    counts = np.zeros((t, j), dtype=np.int64)
    if radius <= 0 or k <= 0:
        return out, counts
    queries = joints_obj.reshape(-1, 3)
    _, nearest = obj.nearest(queries)
    near = np.flatnonzero(nearest < radius)            # only joints with a sample point in reach
    idx, owner = obj.within(queries[near], radius)
    owner = near[owner]
    # a random subset per joint: results come grouped by joint; where a joint has more than
    # k points, shuffle its group (owner + a uniform key in [0, 1) sorts within groups) and keep k
    found = np.bincount(owner, minlength=t * j)
    big = found[owner] > k
    if big.any():
        sub = np.flatnonzero(big)
        sub = sub[np.argsort(owner[sub] + rng.random(len(sub)), kind="stable")]
        idx[big], owner[big] = idx[sub], owner[sub]
    starts = np.concatenate([[0], np.cumsum(found)[:-1]])
    rank = np.arange(len(idx)) - np.repeat(starts, found)
    keep = rank < k
    out.reshape(t * j, k)[owner[keep], rank[keep]] = idx[keep]
    counts.reshape(-1)[:] = np.minimum(found, k)
    return out, counts


def points_in_frame(obj_points: np.ndarray, obj_normals: np.ndarray, indices: np.ndarray,
                    object_rot: np.ndarray, object_transl: np.ndarray, frame_rot: np.ndarray,
                    frame_pos: np.ndarray) -> np.ndarray:
    """Rebuild sensor points from indices: (…, n, 6) = points + normals in a target frame.

    obj_points/obj_normals (N,3) object frame; indices (T, …, n) (negative = padding, gives
    zeros); object_rot (T,3,3), object_transl (T,3); frame_rot (T, …, 3,3) and frame_pos
    (T, …, 3): the target frame's rotation and origin in the world, with the same leading
    shape as indices minus its last axis. A point's coordinates are
    ``frame_rot.T (R_o p + t_o − frame_pos)``; normals are rotated alike.
    """
    safe = np.where(indices >= 0, indices, 0)
    lead = indices.shape[:-1]
    extra = (1,) * (len(lead) - 1)
    ro = np.broadcast_to(object_rot.reshape((object_rot.shape[0],) + extra + (3, 3)), lead + (3, 3))
    to = np.broadcast_to(object_transl.reshape((object_transl.shape[0],) + extra + (3,)), lead + (3,))
    # combined rotation frame_rot.T @ R_o and offset frame_rot.T (t_o - frame_pos), as batched
    # matmuls over (T*...) small matrices (numpy's matmul; torch's bmm is slower at these sizes)
    dtype = obj_points.dtype
    f_t = np.swapaxes(frame_rot, -1, -2).reshape(-1, 3, 3).astype(np.float64)
    rot = f_t @ ro.reshape(-1, 3, 3)
    off = (f_t @ (to - frame_pos).reshape(-1, 3, 1))[..., 0]
    rot_t = np.swapaxes(rot, 1, 2).astype(dtype)
    p = obj_points[safe].reshape(len(rot), -1, 3)
    nrm = obj_normals[safe].reshape(len(rot), -1, 3)
    pts = (p @ rot_t + off.astype(dtype)[:, None, :]).reshape(indices.shape + (3,))
    nms = (nrm @ rot_t).reshape(indices.shape + (3,))
    out = np.concatenate([pts, nms], -1)
    out[indices < 0] = 0.0
    return out
