"""GRIP's per-frame input features, from a hand in the mean pose carried by the given wrist.

The "mean pose" is the hand model's own ``hands_mean`` articulation (MANO's convention) with
zero shape: a pure function of the hand model, so :func:`extract_features` needs nothing but
the segment, the hand and the settings. All of it is given at inference: the wrist trajectory
and the object (its surface sample and pose).

Conventions (as :mod:`pipeline.geometry.sensors`): metres; rotations (3,3) map local to world
(column vectors); a wrist-frame point p of frame t is at ``R_w[t] p + w[t]`` in the world, an
object point q at ``R_o[t] q + t_o[t]``.
"""

from __future__ import annotations

import numpy as np
import torch

from pipeline.geometry.rotations import matrix_to_rotation_6d
from pipeline.geometry.sensors import ObjectPoints
from pipeline.hand.layer import HandModel

FPS = 30.0


def farthest_point_order(points: np.ndarray, n: int) -> np.ndarray:
    """Greedy farthest-point sampling: (n,) int64 indices into points (V,3), starting at the
    point farthest from the centroid (ties: the lowest index). A prefix of the order is itself
    a farthest-point sample, so the first 99 and the first 256 of one order are nested."""
    points = np.asarray(points, np.float64)
    if not 1 <= n <= len(points):
        raise ValueError(f"cannot choose {n} of {len(points)} points")
    order = np.empty(n, np.int64)
    order[0] = int(np.argmax(np.linalg.norm(points - points.mean(0), axis=1)))
    dist = np.linalg.norm(points - points[order[0]], axis=1)
    for k in range(1, n):
        order[k] = int(np.argmax(dist))
        dist = np.minimum(dist, np.linalg.norm(points - points[order[k]], axis=1))
    return order


def mean_pose(hand: HandModel) -> np.ndarray:
    """The hand_pose (45,) axis-angle (rad) that poses ``hand`` in MANO's ``hands_mean``."""
    return np.zeros(45) if not hand.flat_hand_mean else hand.hands_mean.double().cpu().numpy()


def mean_hand(hand: HandModel) -> tuple[np.ndarray, np.ndarray]:
    """The zero-shape hand in the mean pose in its wrist frame (wrist joint at the origin,
    identity global orientation): vertices (V,3) and joints (21,3) float64, metres."""
    pose = torch.as_tensor(mean_pose(hand), dtype=hand.v_template.dtype)[None]
    with torch.no_grad():
        out = hand(pose.new_zeros(1, 3), pose)
    wrist = out.joints[0, 0]
    return (out.vertices[0] - wrist).double().numpy(), (out.joints[0] - wrist).double().numpy()


def palm_normal(joints: np.ndarray) -> np.ndarray:
    """Unit normal (3,) of the palm plane through the wrist (0), index (1) and pinky (7)
    knuckles of joints (21,3), pointing to the side the fingertips (16-20) curl to."""
    n = np.cross(joints[1] - joints[0], joints[7] - joints[0])
    n = n / np.linalg.norm(n)
    return n if np.dot(joints[16:21].mean(0) - joints[[0, 1, 7]].mean(0), n) >= 0 else -n


def hemisphere_basis(n: int, radius: float, center: np.ndarray, normal: np.ndarray, seed: int) -> np.ndarray:
    """n points (n,3) uniform in the solid half ball {|x - center| <= radius, (x - center).normal >= 0},
    by seeded rejection sampling in the bounding cube."""
    rng = np.random.default_rng(seed)
    out = np.zeros((0, 3))
    while len(out) < n:
        x = rng.uniform(-radius, radius, size=(4 * n, 3))
        x = x[(np.linalg.norm(x, axis=1) <= radius) & (x @ normal >= 0)]
        out = np.concatenate([out, x])
    return np.asarray(center, np.float64) + out[:n]


def object_distances(obj: ObjectPoints, local: np.ndarray, wrist_pos: np.ndarray, wrist_rot: np.ndarray,
                     object_rot: np.ndarray, object_transl: np.ndarray) -> np.ndarray:
    """Distance (T,P) metres from wrist-frame points local (P,3) or (T,P,3), carried by the
    wrist (T,3)/(T,3,3), to the nearest point of the object's sample at its pose (T,3,3)/(T,3)."""
    local = np.broadcast_to(np.asarray(local, np.float64), (len(wrist_pos),) + np.shape(local)[-2:])
    world = np.einsum("tij,tpj->tpi", wrist_rot, local) + wrist_pos[:, None]
    in_obj = np.einsum("tji,tpj->tpi", object_rot, world - object_transl[:, None])   # R_o^T (x - t_o)
    _, d = obj.nearest(in_obj.reshape(-1, 3))
    return d.reshape(local.shape[:2])


def future_window(values: np.ndarray, horizon: int) -> np.ndarray:
    """values (T,) -> (T, horizon): row t holds values[t .. t+horizon-1], the last value
    repeated past the end."""
    idx = np.minimum(np.arange(len(values))[:, None] + np.arange(horizon), len(values) - 1)
    return values[idx]


def wrist_features(wrist_pos: np.ndarray, wrist_rot: np.ndarray, object_rot: np.ndarray,
                   object_transl: np.ndarray) -> np.ndarray:
    """(T,18): the object's pose in the wrist frame of frame t (6-D rotation R_w^T R_o and
    translation R_w^T (t_o - w), m) and the wrist's motion t -> t+1 in it (6-D rotation
    R_w[t]^T R_w[t+1] and velocity R_w[t]^T (w[t+1] - w[t]) * fps, m/s; the last frame repeats
    its predecessor's motion, zero for a single frame)."""
    rt = np.swapaxes(wrist_rot, -1, -2)
    obj_rot = matrix_to_rotation_6d(rt @ object_rot)
    obj_pos = np.einsum("tij,tj->ti", rt, object_transl - wrist_pos)
    t = len(wrist_pos)
    cur = np.clip(np.arange(t), 0, max(t - 2, 0))          # the last frame takes its predecessor's motion
    nxt = np.minimum(cur + 1, t - 1)
    motion_rot = matrix_to_rotation_6d(rt[cur] @ wrist_rot[nxt])
    velocity = np.einsum("tij,tj->ti", rt[cur], wrist_pos[nxt] - wrist_pos[cur]) * FPS
    return np.concatenate([obj_rot, obj_pos, motion_rot, velocity], 1)
