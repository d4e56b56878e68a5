"""The networks' inputs on one trajectory: the canonical scene (resampled to the model's rate,
mirrored to a right hand) and the cube and sphere sensor inputs in it.

Units: metres; rotations (3,3) map local to world (column vectors); the object's vertices at
frame t are ``R_t v + t_t``; the wrist frame of frame t is (R_w[t], w[t]) with ``R_w`` = the
MANO global orientation and ``w`` = the wrist joint.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from model.trajectory import Trajectory
from pipeline.data.sensor_cache import joint_frames, sphere_indices
from pipeline.geometry.mirror import MIRROR
from pipeline.geometry.object_frame import wrist_to_world
from pipeline.geometry.resample import lerp_frames, resample_weights, slerp_matrices
from pipeline.geometry.rotations import axis_angle_to_matrix, mirror_matrix
from pipeline.geometry.sensors import CubeSpec, ObjectPoints, cube_sensor, points_in_frame


@dataclass(frozen=True)
class Scene:
    """Canonical (right-hand) inputs at the model's rate: wrist_pos (T,3), wrist_rot
    (T,3,3), object_rot (T,3,3), object_transl (T,3), world frame."""

    wrist_pos: np.ndarray
    wrist_rot: np.ndarray
    object_rot: np.ndarray
    object_transl: np.ndarray


def canonical_scene(traj: Trajectory, fps: float) -> Scene:
    """The trajectory resampled to ``fps`` and mirrored to a right hand when it is a left."""
    lo, hi, s, _ = resample_weights(traj.num_frames, traj.fps, fps)
    wrist_pos = lerp_frames(np.asarray(traj.wrist_pos, np.float64), lo, hi, s)
    wrist_rot = slerp_matrices(axis_angle_to_matrix(np.asarray(traj.wrist_orient, np.float64)), lo, hi, s)
    object_rot = slerp_matrices(np.asarray(traj.object_rot, np.float64), lo, hi, s)
    object_transl = lerp_frames(np.asarray(traj.object_transl, np.float64), lo, hi, s)
    if traj.side == "left":
        wrist_pos, wrist_rot = wrist_pos * MIRROR, mirror_matrix(wrist_rot)
        object_rot, object_transl = mirror_matrix(object_rot), object_transl * MIRROR
    return Scene(wrist_pos, wrist_rot, object_rot, object_transl)


def cube_input(obj: ObjectPoints, scene: Scene, spec: CubeSpec, rng: np.random.Generator
               ) -> tuple[np.ndarray, np.ndarray]:
    """The initializer's cube input: points + normals (T,N,6) float32 in the wrist frame
    (zeros where invalid) and valid (T,) bool; N = spec.n_points."""
    idx, valid, _ = cube_sensor(obj, scene.wrist_pos, scene.wrist_rot, scene.object_rot, scene.object_transl,
                                spec, rng)
    idx = np.where(valid[:, None], idx, -1)
    pts, nrm = obj.points.astype(np.float32), obj.normals.astype(np.float32)
    cube = points_in_frame(pts, nrm, idx, scene.object_rot, scene.object_transl, scene.wrist_rot, scene.wrist_pos)
    return cube.astype(np.float32), valid


def sphere_input(obj: ObjectPoints, joints_local: np.ndarray, scene: Scene, template: np.ndarray, radius: float,
                 k: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """The displacement network's sphere input at joints (T,21,3) in the wrist frame: up to
    k points within ``radius`` of each joint, points + normals in the joint's template frame
    (analytic IK against ``template`` (21,3)) -> sphere (T,21,k,6) float32, mask (T,21,k) bool."""
    joints_local = np.asarray(joints_local, np.float64)
    idx, _ = sphere_indices(obj, joints_local, scene.wrist_pos, scene.wrist_rot, scene.object_rot,
                            scene.object_transl, radius, k, rng)
    rot = joint_frames(joints_local, template)                                     # (T,21,3,3) wrist frame
    frame_rot = scene.wrist_rot[:, None] @ rot
    frame_pos = wrist_to_world(joints_local, scene.wrist_pos, scene.wrist_rot)
    pts, nrm = obj.points.astype(np.float32), obj.normals.astype(np.float32)
    sphere = points_in_frame(pts, nrm, idx, scene.object_rot, scene.object_transl, frame_rot, frame_pos)
    return sphere.astype(np.float32), idx >= 0
