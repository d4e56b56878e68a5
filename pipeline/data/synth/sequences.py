"""Synthetic GRAB-like MoCap: approach, grasp, lift-move-turn, optional release.

At 120 fps: the hand approaches from 15-30 cm along a minimum-jerk path while the fingers
close from the open pre-shape (the object stands still on the table until grasped); the
hand then carries the object rigidly for 1-3 s (lift, move, turn); optionally it sets the
object down, opens and withdraws. The other hand rests flat, far from the object. Left-hand
sequences use a right-hand grasp synthesized on the mirrored object, mirrored back.
Metres, radians, world z up; object poses in the column convention ``R v + t``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
import trimesh
from scipy.spatial import cKDTree

from pipeline.data.grab import GRAB_FPS, hand_part_id
from pipeline.data.synth.grasps import GraspSynthesizer
from pipeline.geometry.object_field import ObjectField
from pipeline.geometry.object_frame import to_object_frame
from pipeline.geometry.rotations import (axis_angle_to_matrix, matrix_to_axis_angle, mirror_axis_angle,
                                         mirror_points, slerp_axis_angle)
from pipeline.hand.layer import HandModel
from pipeline.hand.rigid import apply_rigid

TABLE_TOP = 0.75
INTENTS = ("lift", "pass", "offhand", "use", "inspect")


@dataclass(frozen=True)
class SequenceSettings:
    """Timing (s), distances (m), angles (deg) of the synthetic sequences."""

    approach_s: tuple[float, float] = (1.0, 1.5)
    hold_s: tuple[float, float] = (1.0, 3.0)
    open_s: float = 0.4
    withdraw_s: float = 0.6
    approach_distance: tuple[float, float] = (0.15, 0.30)
    lift: tuple[float, float] = (0.10, 0.25)
    turn_deg: tuple[float, float] = (20.0, 60.0)
    contact_threshold: float = 0.003
    clearance: float = 0.004   # the hand stays this far from the object before the fingers close
    tries: int = 6


def min_jerk(tau: np.ndarray) -> np.ndarray:
    """Minimum-jerk progress 10t^3 - 15t^4 + 6t^5 of t in [0, 1] (clipped)."""
    t = np.clip(tau, 0.0, 1.0)
    return t**3 * (10 - 15 * t + 6 * t * t)


def _random_rotation(rng: np.random.Generator, angle: float) -> np.ndarray:
    axis = rng.normal(size=3)
    return axis_angle_to_matrix(axis / np.linalg.norm(axis) * angle)


def _yaw(angle: float) -> np.ndarray:
    return axis_angle_to_matrix(np.array([0.0, 0.0, angle]))


def _interp_rotations(r0: np.ndarray, r1: np.ndarray, s: np.ndarray) -> np.ndarray:
    """(T,3,3) SLERP from r0 to r1 at progress s (T,)."""
    a0 = np.broadcast_to(matrix_to_axis_angle(r0), (len(s), 3))
    a1 = np.broadcast_to(matrix_to_axis_angle(r1), (len(s), 3))
    return axis_angle_to_matrix(slerp_axis_angle(np.ascontiguousarray(a0), np.ascontiguousarray(a1), s))


def _interp_pose(p0: np.ndarray, p1: np.ndarray, s: np.ndarray) -> np.ndarray:
    """(T,45) per-joint SLERP between two 45-D poses at progress s (T,)."""
    t = len(s)
    a0 = np.broadcast_to(p0.reshape(15, 3), (t, 15, 3)).copy()
    a1 = np.broadcast_to(p1.reshape(15, 3), (t, 15, 3)).copy()
    return slerp_axis_angle(a0, a1, np.repeat(s[:, None], 15, 1)).reshape(t, 45)


class HandPoser:
    """Batched posing of one subject's hand (one side), chunked to bound memory."""

    def __init__(self, model: HandModel, betas: np.ndarray, chunk: int = 128):
        self.model, self.chunk = model, chunk
        self.betas = torch.as_tensor(betas, dtype=model.v_template.dtype)[None]
        with torch.no_grad():
            zero = torch.zeros(1, 3, dtype=model.v_template.dtype)
            rest = model(zero, torch.zeros(1, 45, dtype=zero.dtype), betas=self.betas)
        self.root = rest.joints[0, 0].double().numpy()
        self.template = rest.vertices[0].double().numpy()
        self.part = model.weights.argmax(1).numpy()

    def vertices(self, global_orient, hand_pose, transl) -> np.ndarray:
        out = []
        dtype = self.model.v_template.dtype
        for i in range(0, len(global_orient), self.chunk):
            sl = slice(i, i + self.chunk)
            b = len(global_orient[sl])
            with torch.no_grad():
                o = self.model(torch.as_tensor(global_orient[sl], dtype=dtype), torch.as_tensor(hand_pose[sl], dtype=dtype),
                               betas=self.betas.expand(b, -1), transl=torch.as_tensor(transl[sl], dtype=dtype))
            out.append(o.vertices.double().numpy())
        return np.concatenate(out)


def resting_pose(mesh: trimesh.Trimesh, yaw: float, xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Object pose standing on the table top: rotation (3,3) (yaw about z) and translation (3,)."""
    rot = _yaw(yaw)
    z = TABLE_TOP - (mesh.vertices @ rot.T)[:, 2].min()
    return rot, np.array([xy[0], xy[1], z])


def generate_sequence(synth: GraspSynthesizer, right: HandPoser, left: HandPoser, mesh: trimesh.Trimesh,
                      field: ObjectField, mirrored_field: ObjectField, samples: tuple[np.ndarray, np.ndarray],
                      side: str, release: bool, rng: np.random.Generator,
                      settings: SequenceSettings = SequenceSettings()) -> dict | None:
    """One sequence's arrays, or None if no clean grasp/approach was found.

    Returns: side, grasp_type, fps, object_rotation (T,3,3), object_translation (T,3), hand
    (dict of global_orient, fullpose, transl for the acting hand), idle (same for the other
    hand), contact (T, n_object_vertices) int8 GRAB ids, grasp_frame, release_frame (or -1),
    min_distance (T,) closest hand-object signed distance per frame (m).
    """
    s = settings
    points, normals = samples
    poser = right if side == "right" else left
    floor = float(np.asarray(mesh.vertices)[:, 2].min())  # the table top in the object's frame
    for _ in range(s.tries):
        if side == "right":
            grasp = synth.synthesize(field, points, normals, rng, min_normal_z=-0.2, floor_z=floor)
        else:  # a right grasp on the mirrored object, mirrored back: a left grasp on the object
            grasp = synth.synthesize(mirrored_field, mirror_points(points), mirror_points(normals), rng,
                                     min_normal_z=-0.2, floor_z=floor)
        if grasp is None:
            return None
        g_orient, g_transl, g_pose, o_pose = grasp["global_orient"], grasp["transl"], grasp["hand_pose"], grasp["open_pose"]
        normal = grasp["contact_normal"]
        if side == "left":
            g_orient, g_transl, normal = mirror_axis_angle(g_orient), mirror_points(g_transl), mirror_points(normal)
            g_pose = mirror_axis_angle(g_pose.reshape(15, 3)).reshape(45)
            o_pose = mirror_axis_angle(o_pose.reshape(15, 3)).reshape(45)
        out = _timeline(poser, mesh, field, g_orient, g_transl, g_pose, o_pose, normal, release, rng, s)
        if out is not None:
            out.update(side=side, grasp_type=grasp["grasp_type"], fps=GRAB_FPS)
            out["idle"] = _idle_hand(len(out["object_translation"]), side, out["object_translation"][0], right, left)
            return out
    return None


def _timeline(poser, mesh, field, g_orient, g_transl, g_pose, o_pose, normal, release, rng, s):
    fps = GRAB_FPS
    n_app = int(round(rng.uniform(*s.approach_s) * fps))
    n_hold = int(round(rng.uniform(*s.hold_s) * fps))
    n_open = int(round(s.open_s * fps)) if release else 0
    n_wd = int(round(s.withdraw_s * fps)) if release else 0
    r0, t0 = resting_pose(mesh, rng.uniform(-np.pi, np.pi), rng.uniform(-0.15, 0.15, 2) + np.array([0.0, 0.45]))
    root = poser.root
    # grasp in the world at the resting pose
    w_orient, w_transl = apply_rigid(g_orient, g_transl, root, r0, t0)
    up = np.array([0.0, 0.0, 1.0])
    away = r0 @ normal + 0.6 * up
    away /= np.linalg.norm(away)
    start_transl = w_transl + rng.uniform(*s.approach_distance) * away
    start_rot = _random_rotation(rng, np.deg2rad(rng.uniform(10, 30))) @ axis_angle_to_matrix(w_orient)
    tau = np.linspace(0.0, 1.0, n_app)
    prog = min_jerk(tau)
    app_rot = _interp_rotations(start_rot, axis_angle_to_matrix(w_orient), prog)
    app_transl = start_transl + prog[:, None] * (w_transl - start_transl)
    finger = min_jerk((tau - 0.55) / 0.45)
    app_pose = _interp_pose(o_pose, g_pose, finger)
    # hold: carry the object rigidly (lift, move, turn), optionally set it down again
    r_up = _random_rotation(rng, np.deg2rad(rng.uniform(*s.turn_deg))) @ r0
    t_up = t0 + np.r_[rng.uniform(-0.12, 0.12, 2), rng.uniform(*s.lift)]
    if release:
        n_a = int(0.6 * n_hold)
        r_dn = _yaw(rng.uniform(-0.8, 0.8)) @ r0  # set down upright, turned about z
        xy = t0[:2] + rng.uniform(-0.12, 0.12, 2)
        t_dn = np.array([xy[0], xy[1], TABLE_TOP - (mesh.vertices @ r_dn.T)[:, 2].min()])
        p1, p2 = min_jerk(np.linspace(0, 1, n_a)), min_jerk(np.linspace(0, 1, n_hold - n_a))
        hold_rot = np.concatenate([_interp_rotations(r0, r_up, p1), _interp_rotations(r_up, r_dn, p2)])
        hold_t = np.concatenate([t0 + p1[:, None] * (t_up - t0), t_up + p2[:, None] * (t_dn - t_up)])
    else:
        p = min_jerk(np.linspace(0, 1, n_hold))
        hold_rot, hold_t = _interp_rotations(r0, r_up, p), t0 + p[:, None] * (t_up - t0)
    h_orient, h_transl = apply_rigid(np.broadcast_to(g_orient, (n_hold, 3)), np.broadcast_to(g_transl, (n_hold, 3)),
                                     root, hold_rot, hold_t)
    parts_rot = [np.broadcast_to(r0, (n_app, 3, 3)), hold_rot]
    parts_t = [np.broadcast_to(t0, (n_app, 3)), hold_t]
    orient = [matrix_to_axis_angle(app_rot), h_orient]
    transl = [app_transl, h_transl]
    pose = [app_pose, np.broadcast_to(g_pose, (n_hold, 45))]
    if release:
        last_rot, last_t = hold_rot[-1], hold_t[-1]
        opening = _interp_pose(g_pose, o_pose, min_jerk(np.linspace(0, 1, n_open)))
        back = last_rot @ normal + 0.6 * up
        back /= np.linalg.norm(back)
        wd = min_jerk(np.linspace(0, 1, n_wd))[:, None] * 0.15 * back
        parts_rot += [np.broadcast_to(last_rot, (n_open + n_wd, 3, 3))]
        parts_t += [np.broadcast_to(last_t, (n_open + n_wd, 3))]
        orient += [np.broadcast_to(h_orient[-1], (n_open + n_wd, 3))]
        transl += [np.broadcast_to(h_transl[-1], (n_open, 3)), h_transl[-1] + wd]
        pose += [opening, np.broadcast_to(o_pose, (n_wd, 45))]
    obj_rot, obj_t = np.concatenate(parts_rot), np.concatenate(parts_t)
    hand = {"global_orient": np.concatenate(orient), "transl": np.concatenate(transl),
            "fullpose": np.ascontiguousarray(np.concatenate(pose))}
    # While carried the hand is rigid in the object's frame: pose only the frames before and
    # after the hold, and move the grasp frame's object-frame vertices with the object.
    n = len(obj_t)
    free = np.r_[0:n_app, n_app + n_hold:n]
    verts = poser.vertices(hand["global_orient"][free], hand["fullpose"][free], hand["transl"][free])
    local = to_object_frame(verts, obj_rot[free], obj_t[free])
    grasp_local = local[n_app - 1]
    hold_z = np.einsum("vj,tj->tv", grasp_local, hold_rot[:, 2]) + hold_t[:, 2:3]   # world z while carried
    if min(verts[..., 2].min(), hold_z.min()) < TABLE_TOP - 0.002:
        return None  # the hand would go through the table
    free_dist = field.fast_signed_distance(local)  # (T_free,V)
    min_d = np.empty(n)
    min_d[free] = free_dist.min(1)
    min_d[n_app:n_app + n_hold] = free_dist[n_app - 1].min()
    closing_start = int(np.argmax(finger > 0)) if (finger > 0).any() else n_app
    if (min_d[:closing_start] < s.clearance).any():
        return None  # touched the object before the fingers began to close
    contact = _contacts(local, free, min_d, mesh, poser.part, "right" if poser.model.side == "right" else "left",
                        s.contact_threshold, n_app, n_hold)
    return {"object_rotation": obj_rot, "object_translation": obj_t, "hand": hand, "contact": contact,
            "grasp_frame": n_app - 1, "release_frame": n_app + n_hold if release else -1, "min_distance": min_d}


def _contacts(local, frames, min_d, mesh, part, side, threshold, n_app, n_hold):
    """(T, n_object_vertices) int8: GRAB id of the nearest hand part within ``threshold``.

    local (F,V,3): the hand's object-frame vertices at frames ``frames`` (F,) -- every frame
    but the hold ones, whose relative hand-object configuration is the grasp frame's
    (``n_app - 1``), so they reuse its map; min_d (T,) closest signed distance per frame."""
    t = len(min_d)
    obj_v = np.asarray(mesh.vertices)
    contact = np.zeros((t, len(obj_v)), dtype=np.int8)
    ids = np.array([hand_part_id(side, j) for j in range(16)], dtype=np.int8)[part]

    def frame_map(points):
        tree = cKDTree(points)
        d, nearest = tree.query(obj_v, distance_upper_bound=threshold)
        hit = np.isfinite(d)
        out = np.zeros(len(obj_v), dtype=np.int8)
        out[hit] = ids[nearest[hit]]
        return out

    near = min_d <= threshold
    for k, i in enumerate(frames):
        if near[i]:
            contact[i] = frame_map(local[k])
    contact[n_app:n_app + n_hold] = contact[n_app - 1]
    return contact


def _idle_hand(t: int, acting: str, object_position: np.ndarray, right: HandPoser, left: HandPoser) -> dict:
    """The other hand, flat and palm down on the table, 0.45 m to the side of the object."""
    idle_side = "left" if acting == "right" else "right"
    poser = left if idle_side == "left" else right
    palm_down = np.array([np.pi / 2, 0.0, 0.0]) if idle_side == "right" else mirror_axis_angle(np.array([np.pi / 2, 0.0, 0.0]))
    offset = np.array([0.45 if idle_side == "right" else -0.45, 0.0, 0.0])
    wrist = np.array([object_position[0], object_position[1], TABLE_TOP + 0.02]) + offset
    transl = wrist - poser.root
    return {"global_orient": np.broadcast_to(palm_down, (t, 3)).copy(), "transl": np.broadcast_to(transl, (t, 3)).copy(),
            "fullpose": np.zeros((t, 45))}

