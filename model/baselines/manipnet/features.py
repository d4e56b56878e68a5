"""ManipNet's inputs on MANO (facts: ../shared/BASELINES.md), all in the current wrist frame.

- hand pose: the 21 joint positions (m) and the 16 MANO joints' rotations as 6-D (the first two
  rows of each joint's accumulated rotation, :func:`pipeline.geometry.rotations.matrix_to_rotation_6d`);
- trajectory (:func:`trajectory_features`): 21 samples over t-0.5 s .. t+0.5 s of the wrist
  position, forward / up vectors, the object's centroid and its angular velocity relative to
  the wrist;
- ambient sensor (:func:`ambient_sensor`): a cube grid fixed in the wrist frame, each cell
  ``0`` when no object sample point lies in it, else ``1 - d / cell`` with d the distance of
  the cell centre to the closest sample point in the cell;
- ray and distance sensors (:func:`pose_sensors`): signed distances along the normals of
  palm-side skin vertices and the signed distances of the 21 joints, at future times, the
  current hand carried rigidly by the future wrist and the object at its future pose.

Conventions as :mod:`pipeline.geometry.sensors`: metres; rotations (3,3) map local to world;
an object point v is at ``R_o v + t_o``; a world point x has wrist coordinates
``R_w^T (x - w)``. The hand's geometry (:class:`HandGeometry`) comes from the hand model:
the palm side is the direction the fingertips move from the flat hand to the model's mean
pose, the palm-side vertices are picked by farthest point sampling among those whose normal
points that way -- never by fixed vertex ids.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import open3d as o3d
import torch
import trimesh

from pipeline.geometry.rotations import axis_angle_to_matrix, matrix_to_rotation_6d
from pipeline.geometry.sensors import ObjectPoints
from pipeline.hand.kinematic_tree import PARENTS_16
from pipeline.hand.layer import HandModel

MIDDLE_KNUCKLE = 4      # MANO joint 4: the middle finger's first joint


@dataclass(frozen=True)
class HandGeometry:
    """What the sensors need of the zero-shape hand, in its rest wrist frame (wrist joint at
    the origin, MANO's canonical axes = the wrist frame's): joints_rest (16,3), the palm-side
    vertices' rest positions verts_rest (P,3), rest normals normals_rest (P,3) and skinning
    weights weights (P,16); palm_dir (3,) unit, finger_dir (3,) unit (wrist -> middle
    knuckle); knuckle (3,) the rest middle knuckle."""

    joints_rest: np.ndarray
    verts_rest: np.ndarray
    normals_rest: np.ndarray
    weights: np.ndarray
    palm_dir: np.ndarray
    finger_dir: np.ndarray
    knuckle: np.ndarray


def farthest_point_sampling(points: np.ndarray, n: int) -> np.ndarray:
    """Indices (min(n, N),) of a farthest point sample of points (N,3), starting at the
    point farthest from their centroid (deterministic)."""
    n = min(n, len(points))
    chosen = [int(np.argmax(np.linalg.norm(points - points.mean(0), axis=1)))]
    dist = np.linalg.norm(points - points[chosen[0]], axis=1)
    for _ in range(n - 1):
        chosen.append(int(np.argmax(dist)))
        dist = np.minimum(dist, np.linalg.norm(points - points[chosen[-1]], axis=1))
    return np.asarray(chosen, np.int64)


def hand_geometry(hand: HandModel, n_vertices: int, min_cos: float = 0.5) -> HandGeometry:
    """The :class:`HandGeometry` of ``hand``: palm side from the flat hand and the model's
    ``hands_mean`` pose (the fingertips' mean displacement, orthogonal to the finger
    direction); ``n_vertices`` palm-side vertices by farthest point sampling among those
    whose rest normal has cosine >= ``min_cos`` with it."""
    with torch.no_grad():
        zeros = hand.v_template.new_zeros
        flat = hand(zeros(1, 3), zeros(1, 45))
        curled = hand(zeros(1, 3), hand.hands_mean[None].to(hand.v_template.dtype))
    origin = flat.joints[0, 0].double().numpy()
    joints = flat.joints[0].double().numpy() - origin
    verts = flat.vertices[0].double().numpy() - origin
    knuckle = joints[MIDDLE_KNUCKLE]
    finger = knuckle / np.linalg.norm(knuckle)
    move = (curled.joints[0, 16:] - curled.joints[0, :1] - flat.joints[0, 16:] + flat.joints[0, :1]).double().numpy().mean(0)
    palm = move - (move @ finger) * finger
    palm /= np.linalg.norm(palm)
    normals = np.asarray(trimesh.Trimesh(verts, hand.faces.numpy(), process=False).vertex_normals, np.float64)
    candidates = np.flatnonzero(normals @ palm >= min_cos)
    pick = candidates[farthest_point_sampling(verts[candidates], n_vertices)]
    weights = hand.weights.double().numpy()[pick]
    return HandGeometry(joints[:16], verts[pick], normals[pick], weights, palm, finger, knuckle)


def skin_vertices(geom: HandGeometry, rot: np.ndarray, joints: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Linear blend skinning of the palm-side vertices (no pose blend shapes) from a pose
    given as the 16 joints' rotations rot (..., 16, 3, 3) and positions joints (..., 16|21, 3)
    in the wrist frame -> vertices (..., P, 3) m and unit normals (..., P, 3)."""
    joints = joints[..., :16, :]
    local = np.swapaxes(geom.verts_rest[None, :, :] - geom.joints_rest[:, None, :], -1, -2)   # (16,3,P)
    w = geom.weights.T[:, None, :]                                                           # (16,1,P)
    verts = ((rot @ local + joints[..., :, :, None]) * w).sum(-3)                             # (...,3,P)
    normals = ((rot @ geom.normals_rest.T[None]) * w).sum(-3)
    verts, normals = np.swapaxes(verts, -1, -2), np.swapaxes(normals, -1, -2)
    return verts, normals / np.linalg.norm(normals, axis=-1, keepdims=True)


def chain_rotations(hand_pose: np.ndarray) -> np.ndarray:
    """hand_pose (T,45) axis-angle (15 joints' local rotations, MANO order) -> the 16 joints'
    rotations (T,16,3,3) accumulated along the kinematic chain, the wrist's identity (the
    hand model's transforms under a zero global orientation)."""
    local = axis_angle_to_matrix(np.asarray(hand_pose, np.float64).reshape(-1, 15, 3))
    out = np.empty((len(local), 16, 3, 3))
    out[:, 0] = np.eye(3)
    for j in range(1, 16):
        out[:, j] = out[:, PARENTS_16[j]] @ local[:, j - 1]
    return out


def pose_features(hand_pose: np.ndarray, joints_local: np.ndarray) -> dict[str, np.ndarray]:
    """A pose as ManipNet reads it: joints (T,21,3) (``joints_local``, wrist frame, m) and
    rot6d (T,16,6) of the joints' rotations (:func:`chain_rotations` of ``hand_pose`` (T,45))."""
    rot = chain_rotations(hand_pose)
    return {"joints": np.asarray(joints_local, np.float32), "rot6d": matrix_to_rotation_6d(rot).astype(np.float32)}


def _interp(values: np.ndarray, at: np.ndarray) -> np.ndarray:
    """values (T,...) linearly interpolated at fractional frames ``at`` (any shape), clamped
    to [0, T-1] -> at.shape + values.shape[1:]."""
    at = np.clip(at, 0, len(values) - 1)
    lo = np.floor(at).astype(np.int64)
    hi = np.minimum(lo + 1, len(values) - 1)
    s = (at - lo).reshape(at.shape + (1,) * (values.ndim - 1))
    return values[lo] * (1 - s) + values[hi] * s


def _log_rotation(m: np.ndarray) -> np.ndarray:
    """(...,3,3) rotations -> (...,3) axis-angle (rad), for angles below pi."""
    cos = np.clip((np.trace(m, axis1=-2, axis2=-1) - 1) / 2, -1.0, 1.0)
    angle = np.arccos(cos)
    vec = np.stack([m[..., 2, 1] - m[..., 1, 2], m[..., 0, 2] - m[..., 2, 0], m[..., 1, 0] - m[..., 0, 1]], -1)
    scale = np.where(angle > 1e-6, angle / (2 * np.sin(np.maximum(angle, 1e-6))), 0.5)
    return vec * scale[..., None]


def trajectory_features(wrist_pos: np.ndarray, wrist_rot: np.ndarray, object_rot: np.ndarray,
                        object_transl: np.ndarray, centroid: np.ndarray, fps: float, samples: int = 21,
                        span: float = 0.5) -> np.ndarray:
    """(T, samples, 15) float32: at ``samples`` times evenly over t-span .. t+span s (ends
    clamped to the segment), in the wrist frame of t: the wrist position (3), its forward and
    up vectors (the wrist frame's x and y axes, 6), the object's centroid (3: ``centroid``
    (3,) in the object's frame) and the object's angular velocity relative to the wrist (3,
    rad/s). wrist_pos (T,3), wrist_rot (T,3,3), object_rot (T,3,3), object_transl (T,3)."""
    t = len(wrist_pos)
    offsets = np.linspace(-span, span, samples) * fps                                 # frames
    at = np.arange(t)[:, None] + offsets[None]                                        # (T,S)
    rel = np.einsum("tji,tjk->tik", wrist_rot, object_rot)                            # object in wrist coords
    step = np.einsum("tij,tkj->tik", rel[1:], rel[:-1]) if t > 1 else np.zeros((0, 3, 3))
    omega = _log_rotation(step) * fps if t > 1 else np.zeros((0, 3))                  # (T-1,3) in wrist coords of the later frame
    omega = np.concatenate([omega[:1], omega], 0) if t > 1 else np.zeros((1, 3))
    omega_w = np.einsum("tij,tj->ti", wrist_rot, omega)                               # world axes
    obj_c = np.einsum("tij,j->ti", object_rot, centroid) + object_transl
    pos = _interp(wrist_pos, at)                                                      # (T,S,3) world
    axes = _interp(wrist_rot[:, :, :2].transpose(0, 2, 1).reshape(t, 6), at).reshape(t, samples, 2, 3)
    obj = _interp(obj_c, at)
    om = _interp(omega_w, at)
    r_t = np.swapaxes(wrist_rot, 1, 2)[:, None]                                       # (T,1,3,3): world -> wrist t
    local = lambda v: np.einsum("tsij,tsj->tsi", np.broadcast_to(r_t, v.shape[:2] + (3, 3)), v)
    feats = [local(pos - wrist_pos[:, None]), local(axes[:, :, 0]), local(axes[:, :, 1]),
             local(obj - wrist_pos[:, None]), local(om)]
    return np.concatenate(feats, -1).astype(np.float32)


def grid_centres(geom: HandGeometry, cells: int, side: float, palm_offset: float,
                 finger_offset: float) -> tuple[np.ndarray, np.ndarray]:
    """The ambient grid in the wrist frame: its centre (3,) (the rest middle knuckle moved
    ``palm_offset`` m to the palm side and ``finger_offset`` m along the fingers) and its
    cell centres (cells**3, 3), axes along the wrist frame's, x slowest."""
    centre = geom.knuckle + palm_offset * geom.palm_dir + finger_offset * geom.finger_dir
    ticks = (np.arange(cells) + 0.5) * (side / cells) - side / 2
    grid = np.stack(np.meshgrid(ticks, ticks, ticks, indexing="ij"), -1).reshape(-1, 3)
    return centre, centre + grid


def ambient_sensor(obj: ObjectPoints, wrist_pos: np.ndarray, wrist_rot: np.ndarray, object_rot: np.ndarray,
                   object_transl: np.ndarray, centre: np.ndarray, cells: int, side: float) -> np.ndarray:
    """(T, cells**3) float32 occupancy of the grid of side ``side`` m centred at ``centre``
    (3,) in the wrist frame (axes the wrist's; cell order as :func:`grid_centres`): 0 for a
    cell holding no sample point, else 1 - (distance of its centre to the closest sample
    point inside it) / cell size. Poses as :func:`trajectory_features`."""
    t = len(wrist_pos)
    cell = side / cells
    r_wo = np.einsum("tji,tjk->tik", object_rot, wrist_rot)                            # wrist -> object axes
    w_obj = np.einsum("tji,tj->ti", object_rot, wrist_pos - object_transl)
    c_obj = w_obj + np.einsum("tij,j->ti", r_wo, centre)
    idx, owner = obj.within(c_obj, side * np.sqrt(3) / 2 + 1e-9)
    best = np.full(t * cells ** 3, np.inf)
    bounds = np.searchsorted(owner, np.arange(t + 1))
    pts = (obj.points / cell).astype(np.float32)                                      # in cell units
    for f in np.flatnonzero(np.diff(bounds)):
        # the frame's candidate points in grid cell units: (R_wo^T (p - w_obj) - centre) / cell + cells/2
        shift = ((centre - side / 2) / cell + (w_obj[f] / cell) @ r_wo[f]).astype(np.float32)
        local = pts[idx[bounds[f]:bounds[f + 1]]] @ r_wo[f].astype(np.float32) - shift
        keep = ((local >= 0) & (local < cells)).all(1)
        local = local[keep]
        ijk = local.astype(np.int64)
        d = np.linalg.norm(local - ijk - 0.5, axis=1) * cell
        np.minimum.at(best, f * cells ** 3 + (ijk[:, 0] * cells + ijk[:, 1]) * cells + ijk[:, 2], d)
    out = np.zeros(t * cells ** 3, np.float32)
    hit = np.isfinite(best)
    out[hit] = 1.0 - best[hit] / cell
    return out.reshape(t, cells ** 3)


class SurfaceProbe:
    """Signed distances to one object (its own frame, as the segment sees it), for the ray
    and distance sensors: rays cast on its mesh (open3d), point distances to its dense
    sample (``points``: the nearest sample point, signed by that point's normal -- within
    the sample's spacing of the mesh distance, and one KD-tree query, where an exact mesh
    query costs ~1.5 ms a call at these sizes). ``margin`` (m) pads the coarse reach test of
    :func:`pose_sensors`."""

    def __init__(self, mesh: trimesh.Trimesh, points: ObjectPoints, margin: float = 0.01) -> None:
        self.points = points
        self.margin = margin
        scene = o3d.t.geometry.RaycastingScene()
        legacy = o3d.geometry.TriangleMesh(o3d.utility.Vector3dVector(np.asarray(mesh.vertices, np.float64)),
                                           o3d.utility.Vector3iVector(np.asarray(mesh.faces, np.int32)))
        scene.add_triangles(o3d.t.geometry.TriangleMesh.from_legacy(legacy))
        self.rays = scene

    def point_distance(self, q: np.ndarray, far: float) -> np.ndarray:
        """q (Q,3) object frame -> signed distance (Q,) m, negative inside, clamped above at ``far``."""
        if len(q) == 0:
            return np.zeros(0)
        idx, d = self.points.nearest(q)
        side = np.einsum("ij,ij->i", q - self.points.points[idx], self.points.normals[idx])
        return np.minimum(np.where(side < 0, -d, d), far)

    def _cast(self, q: np.ndarray, n: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        rays = o3d.core.Tensor(np.concatenate([q, n], 1).astype(np.float32))
        hit = self.rays.cast_rays(rays)
        return hit["t_hit"].numpy().astype(np.float64), hit["primitive_normals"].numpy().astype(np.float64)

    def ray_distance(self, q: np.ndarray, n: np.ndarray, far: float, inside: float) -> np.ndarray:
        """Signed distance along unit directions n (Q,3) from q (Q,3): outside the object the
        distance to the first hit along n (``far`` when none within it), inside (the first
        hit along n leaves the object: its face's normal is along n) minus the distance to
        the surface along -n (at least ``-inside``) -> (Q,) m."""
        if len(q) == 0:
            return np.zeros(0)
        t, normal = self._cast(q, n)
        out = np.minimum(t, far)
        exits = np.flatnonzero(np.isfinite(t) & (np.einsum("ij,ij->i", normal, n) > 0))
        if len(exits):
            back, _ = self._cast(q[exits], -n[exits])
            out[exits] = -np.minimum(back, inside)
        return out


def future_frames(t: int, steps: np.ndarray) -> np.ndarray:
    """(T, K) frame indices t + steps, clamped to the last frame."""
    return np.minimum(np.arange(t)[:, None] + steps[None], t - 1)


def pose_sensors(probe: SurfaceProbe, geom: HandGeometry, rot: np.ndarray, joints: np.ndarray, frames: np.ndarray,
                 wrist_pos: np.ndarray, wrist_rot: np.ndarray, object_rot: np.ndarray, object_transl: np.ndarray,
                 ray_far: float, ray_inside: float, dist_far: float) -> tuple[np.ndarray, np.ndarray]:
    """The pose-dependent sensors of N hands: rot (N,16,3,3) and joints (N,21,3) in their
    wrist frames, each carried rigidly to the wrists of frames (N,K) (indices into the pose
    arrays wrist_pos (T,3), wrist_rot, object_rot, object_transl) with the object there ->
    rays (N,K,P) (:meth:`SurfaceProbe.ray_distance` along the palm-side vertex normals) and
    dists (N,K,21) (:meth:`SurfaceProbe.point_distance` of the joints), float32 m. A hand
    whose bounding ball is out of reach of the object gets the clamp values without queries."""
    verts, normals = skin_vertices(geom, rot, joints)                                  # (N,P,3)
    n, k = frames.shape
    r = np.swapaxes(wrist_rot[frames], -1, -2) @ object_rot[frames]                   # (N,K,3,3): rows map to object axes
    o = np.einsum("nkji,nkj->nki", object_rot[frames], wrist_pos[frames] - object_transl[frames])
    pts = np.concatenate([verts, joints], 1)                                           # (N,P+21,3)
    q = pts[:, None] @ r + o[:, :, None]                                               # (N,K,P+21,3) object frame
    d = normals[:, None] @ r
    centre = pts.mean(1)
    radius = np.linalg.norm(pts - centre[:, None], axis=-1).max(1)                     # (N,)
    _, reach = probe.points.nearest(centre[:, None, None] @ r + o[:, :, None])        # (N*K,)
    active = (reach.reshape(n, k) <= radius[:, None] + max(ray_far, dist_far) + probe.margin)
    p = verts.shape[1]
    rays = np.full((n, k, p), ray_far)
    dists = np.full((n, k, joints.shape[1]), dist_far)
    qa = q[active]
    rays[active] = probe.ray_distance(qa[:, :p].reshape(-1, 3), d[active].reshape(-1, 3), ray_far,
                                      ray_inside).reshape(-1, p)
    dists[active] = probe.point_distance(qa[:, p:].reshape(-1, 3), dist_far).reshape(-1, joints.shape[1])
    return rays.astype(np.float32), dists.astype(np.float32)
