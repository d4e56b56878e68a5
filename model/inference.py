"""GEARS on one trajectory: from a wrist and an object trajectory and the object's mesh to
a MANO hand sequence.

Steps (:meth:`GearsPredictor.predict`):

1. resample the inputs to the model's rate (30 fps: linear for positions, SLERP for
   rotations) and, for a left hand, mirror the world to the right (x -> -x, as the frames
   stage does; the object is mirrored in its own frame);
2. the object's dense surface sample (:func:`pipeline.data.sensor_cache.sample_object`,
   seeded by its name) indexed as :class:`ObjectPoints`; the 252-value trajectory feature
   from the exact nearest surface points (:class:`SurfaceQuery`);
3. the cube sensor in the wrist frame -> the Joint Initialization Network -> initialized
   joints (wrist frame);
4. the sphere sensor at the initialized joints, in their template frames (analytic IK
   against the displacement network's template joints) -> the Joint Displacement Network
   over windows (overlapping windows averaged); ``refine_iterations`` more rounds re-sense
   at the refined joints and run the network again;
5. world joints -> :func:`model.fit_mano.fit_mano` (one shape, per-frame pose);
6. the fitted parameters back at the input's frame rate (SLERP / linear), the mesh and
   joints rebuilt from them, and mirrored back for a left hand.

Units: metres, radians; rotations (3,3) map local to world (column vectors); the object's
vertices at frame t are ``R_t v + t_t``; the wrist frame of frame t is (R_w[t], w[t]) with
``R_w`` = the MANO global orientation and ``w`` = the wrist joint.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch
import trimesh

from model.dataset import window_starts
from model.disp_net import JointDisplacementNet, template_joints
from model.fit_mano import FitResult, FitWeights, ObjectTrack, fit_mano
from model.init_net import JointInitNet
from pipeline.data.frames import (SurfaceQuery, lerp_frames, nearest_object_points, resample_weights,
                                  sequence_seed, slerp_axis_angle, slerp_matrices, trajectory_features)
from pipeline.data.records import DataFormatError
from pipeline.data.sensor_cache import CubeParams, joint_frames, rest_hand_center, sample_object, sphere_indices
from pipeline.evaluation.inputs import checked_array, load_npz
from pipeline.geometry.rotations import axis_angle_to_matrix, mirror_axis_angle, mirror_matrix
from pipeline.geometry.sensors import MIRROR, CubeSpec, ObjectPoints, cube_sensor, points_in_frame
from pipeline.hand.layer import HandModel
from pipeline.params import dataclass_params


class TrajectoryInputError(DataFormatError):
    """A trajectory of the wrong shape, with non-finite values or a bad frame rate."""


@dataclass(frozen=True)
class FitParams:
    """params.yaml ``fit_mano``: iterations (L-BFGS outer steps), the regularizer and
    penetration weights (see :mod:`model.fit_mano`), penetration_steps (L-BFGS steps with
    the penetration term, after the joint fit), threads (torch, set by the caller) and workers
    (processes of the ``fit_mano`` stage, one object's segments each; ``gears predict`` fits
    in-process)."""

    iterations: int = 5
    betas: float = FitWeights.betas
    pose: float = FitWeights.pose
    smooth: float = FitWeights.smooth
    accel: float = FitWeights.accel
    penetration: float = FitWeights.penetration
    penetration_steps: int = 2
    threads: int = 1
    workers: int = 1

    @property
    def weights(self) -> FitWeights:
        return FitWeights(self.betas, self.pose, self.smooth, self.accel, self.penetration)


@dataclass(frozen=True)
class PredictParams:
    """params.yaml ``predict``: splits (the stage's), cube_points (points fed to the
    initializer: train_init.cube_points), window and stride (the displacement network's
    windows, frames; a window longer than its max_frames is cut to it), refine_iterations
    (extra re-sense + displacement rounds: the paper's "iterative" ablation; 0 = its
    default), seed (sensor sampling), chunk_frames (frames per initializer pass), threads."""

    splits: tuple[str, ...] = ("test", "val")
    cube_points: int = 256
    window: int = 30
    stride: int = 15
    refine_iterations: int = 0
    seed: int = 0
    chunk_frames: int = 512
    threads: int = 1


@dataclass(frozen=True)
class InferenceParams:
    """Everything inference needs; it must match what the networks were trained on.

    fps: the model's rate (frames.fps); cube: the cube sensor (sensor.cube; ``cube.n_points``
    is ignored, ``predict.cube_points`` are fed); sample_points: the object's dense sample
    (sensor.cube.sample_points); sphere_radius (m), sphere_k (sensor.sphere); predict, fit:
    the ``predict`` and ``fit_mano`` sections."""

    fps: float = 30.0
    cube: CubeParams = field(default_factory=CubeParams)
    sphere_radius: float = 0.025
    sphere_k: int = 300
    predict: PredictParams = field(default_factory=PredictParams)
    fit: FitParams = field(default_factory=FitParams)


def inference_params(params: dict) -> InferenceParams:
    """InferenceParams from a params.yaml dict (frames.fps, sensor.cube, sensor.sphere.radius
    and k, predict, fit_mano); missing sections take the defaults, unknown keys are errors."""
    sensor = params.get("sensor", {}) or {}
    sphere = sensor.get("sphere", {}) or {}
    return InferenceParams(
        fps=float((params.get("frames", {}) or {}).get("fps", 30.0)),
        cube=dataclass_params(CubeParams, sensor.get("cube", {}) or {}, "sensor.cube"),
        sphere_radius=float(sphere.get("radius", 0.025)), sphere_k=int(sphere.get("k", 300)),
        predict=dataclass_params(PredictParams, params.get("predict", {}) or {}, "predict"),
        fit=dataclass_params(FitParams, params.get("fit_mano", {}) or {}, "fit_mano"))


def fit_hand(hand: HandModel, joints_world: np.ndarray, fit: FitParams = FitParams(),
             obj: ObjectTrack | None = None) -> FitResult:
    """MANO fit (one shape, per-frame pose) of ``hand`` to joints (T,21,3), metres; ``obj``:
    the object in the same world, for the penetration term (``fit.penetration``)."""
    return fit_mano(hand, torch.as_tensor(joints_world, dtype=hand.v_template.dtype), fit.weights,
                    iterations=fit.iterations, obj=obj, penetration_steps=fit.penetration_steps)


def mirrored_mesh(mesh: trimesh.Trimesh) -> trimesh.Trimesh:
    """``mesh`` mirrored by x -> -x in its own frame, the face winding flipped so that the
    normals still point out (how a left hand's object is seen in the right-hand world)."""
    return trimesh.Trimesh(np.asarray(mesh.vertices) * MIRROR, np.asarray(mesh.faces)[:, ::-1], process=False)


@dataclass(frozen=True)
class Trajectory:
    """One input: wrist_pos (T,3) the wrist joint, wrist_orient (T,3) MANO global
    orientation (axis-angle), object_transl (T,3), object_rot (T,3,3), fps > 0, side
    "right" | "left" (the hand's own side; left-hand inputs are in the left hand's world)."""

    wrist_pos: np.ndarray
    wrist_orient: np.ndarray
    object_transl: np.ndarray
    object_rot: np.ndarray
    fps: float
    side: str = "right"

    def __post_init__(self) -> None:
        t = len(self.wrist_pos)
        shapes = {"wrist_pos": (t, 3), "wrist_orient": (t, 3), "object_transl": (t, 3), "object_rot": (t, 3, 3)}
        for name, shape in shapes.items():
            arr = np.asarray(getattr(self, name))
            if arr.shape != shape:
                raise TrajectoryInputError(f"{name} has shape {arr.shape}, expected {shape} (T = {t} frames)")
            if not np.isfinite(arr).all():
                raise TrajectoryInputError(f"{name} contains NaN or infinite values")
        if t < 1:
            raise TrajectoryInputError("the trajectory has no frames")
        if not (np.isfinite(self.fps) and self.fps > 0):
            raise TrajectoryInputError(f"fps must be positive, got {self.fps}")
        if self.side not in ("right", "left"):
            raise TrajectoryInputError(f"side must be 'right' or 'left', got {self.side!r}")

    @property
    def num_frames(self) -> int:
        return len(self.wrist_pos)


def read_trajectory_file(path: str | Path, side: str = "right") -> Trajectory:
    """The ``gears predict`` input npz: ``wrist_transl`` (T,3) wrist joint, ``wrist_orient``
    (T,3) axis-angle, ``object_transl`` (T,3), ``object_orient`` (T,3) axis-angle, ``fps``
    (scalar). Errors name the file."""
    path = Path(path)
    data = load_npz(path)
    wrist = checked_array(data, "wrist_transl", path, (None, 3))
    t = len(wrist)
    arrays = {k: checked_array(data, k, path, (t, 3)) for k in ("wrist_orient", "object_transl", "object_orient")}
    fps = checked_array(data, "fps", path, ())
    try:
        return Trajectory(wrist, arrays["wrist_orient"], arrays["object_transl"],
                          axis_angle_to_matrix(arrays["object_orient"]), float(fps), side)
    except TrajectoryInputError as exc:
        raise TrajectoryInputError(f"{path}: {exc}") from None


@dataclass
class Prediction:
    """The result at the input's frame rate, for the input's side.

    joints (T,21,3) and vertices (T,V,3): the fitted MANO hand; faces (F,3) (winding flipped
    for a left hand); global_orient (T,3), hand_pose (T,45) axis-angle (flat_hand_mean),
    betas (10,), transl (T,3): parameters of the ``side`` hand model (left: the mirrored right
    model); network_joints (T,21,3): the displacement network's joints the fit targeted;
    init_joints (T,21,3): the initializer's; fit_error_mm: mean fitted-to-target joint
    distance at the model rate. World frame, metres."""

    joints: np.ndarray
    vertices: np.ndarray
    faces: np.ndarray
    global_orient: np.ndarray
    hand_pose: np.ndarray
    betas: np.ndarray
    transl: np.ndarray
    network_joints: np.ndarray
    init_joints: np.ndarray
    fit_error_mm: float
    side: str
    fps: float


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


def to_world(joints_local: np.ndarray, wrist_pos: np.ndarray, wrist_rot: np.ndarray) -> np.ndarray:
    """Wrist-frame points (T,J,3) -> world ``R_w p + w``; wrist_pos (T,3), wrist_rot (T,3,3)."""
    return np.einsum("tij,tkj->tki", wrist_rot, joints_local) + wrist_pos[:, None]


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
    frame_pos = to_world(joints_local, scene.wrist_pos, scene.wrist_rot)
    pts, nrm = obj.points.astype(np.float32), obj.normals.astype(np.float32)
    sphere = points_in_frame(pts, nrm, idx, scene.object_rot, scene.object_transl, frame_rot, frame_pos)
    return sphere.astype(np.float32), idx >= 0


def run_init_net(net: JointInitNet, traj_feature: np.ndarray, cube: np.ndarray, valid: np.ndarray,
                 chunk_frames: int = 512) -> np.ndarray:
    """Initialized joints (T,21,3) float32, wrist frame, from traj (T,252), cube (T,N,6),
    valid (T,); the network is per frame, run ``chunk_frames`` at a time."""
    out = []
    with torch.no_grad():
        for a in range(0, len(traj_feature), chunk_frames):
            sl = slice(a, a + chunk_frames)
            out.append(net(torch.as_tensor(traj_feature[sl])[None], torch.as_tensor(cube[sl])[None],
                           torch.as_tensor(valid[sl])[None])[0].numpy())
    return np.concatenate(out).astype(np.float32)


def window_plan(frames: int, window: int, stride: int) -> list[tuple[int, int]]:
    """(start, length) of the windows covering ``frames`` frames: every ``stride`` frames
    plus one ending at the last frame; one window of all frames when there are fewer than
    ``window``."""
    if frames <= window:
        return [(0, frames)]
    return [(s, window) for s in window_starts(frames, window, stride)]


def run_disp_net(net: JointDisplacementNet, init_joints: np.ndarray, sphere: np.ndarray, mask: np.ndarray,
                 window: int = 30, stride: int = 15, batch_windows: int = 8) -> np.ndarray:
    """Refined joints (T,21,3) float32, wrist frame: the network over windows of ``window``
    frames (cut to its max_frames) every ``stride``, each frame the mean of the windows
    holding it. init_joints (T,21,3); sphere (T,21,K,6); mask (T,21,K)."""
    t = len(init_joints)
    window = min(window, int(net.positional.shape[0]))
    plan = window_plan(t, window, max(1, stride))
    total = np.zeros((t, 21, 3), np.float64)
    count = np.zeros(t, np.int64)
    with torch.no_grad():
        for b in range(0, len(plan), batch_windows):
            group = plan[b: b + batch_windows]
            length = group[0][1]
            sl = [slice(s, s + length) for s, _ in group]
            out = net(torch.as_tensor(np.stack([init_joints[x] for x in sl])),
                      torch.as_tensor(np.stack([sphere[x] for x in sl])),
                      torch.as_tensor(np.stack([mask[x] for x in sl]))).joints.numpy()
            for x, joints in zip(sl, out):
                total[x] += joints
                count[x] += 1
    return (total / count[:, None, None]).astype(np.float32)


@dataclass
class NetworkJoints:
    """Joints (T,21,3) in the wrist frame at the model's rate: init (the initializer's) and
    full (after the displacement network and any refinement rounds)."""

    init: np.ndarray
    full: np.ndarray


def rest_wrist(hand: HandModel) -> np.ndarray:
    """The zero-shape hand's wrist joint at rest (3,) float64, metres."""
    zeros = hand.v_template.new_zeros
    with torch.no_grad():
        return hand(zeros(1, 3), zeros(1, 45)).joints[0, 0].double().numpy()


def mean_pose_parameters(hand: HandModel, mean_pose: np.ndarray, wrist_pos: np.ndarray, global_orient: np.ndarray
                         ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The trivial baseline: the ``mean_pose`` (45,) articulation, zero shape, placed with its
    wrist joint at wrist_pos (T,3) under global_orient (T,3) -> global_orient (T,3),
    hand_pose (T,45), betas (10,), transl (T,3). (MANO rotates about the wrist joint, so the
    wrist sits at its rest position + transl whatever the rotation.)"""
    pose = np.broadcast_to(np.asarray(mean_pose, np.float64), (len(wrist_pos), 45)).copy()
    return np.asarray(global_orient, np.float64), pose, np.zeros(hand.num_betas), wrist_pos - rest_wrist(hand)


class GearsPredictor:
    """The trained method: initializer, displacement network (None: the "w/o displacement"
    variant), a right-hand :class:`HandModel` (full pose, flat_hand_mean) for the fit."""

    def __init__(self, init_net: JointInitNet, disp_net: JointDisplacementNet | None, hand: HandModel,
                 params: InferenceParams = InferenceParams()) -> None:
        if hand.side != "right":
            raise ValueError("GearsPredictor needs the right-hand model (left hands are mirrored)")
        self.init_net, self.disp_net, self.hand, self.params = init_net.eval(), disp_net, hand, params
        if disp_net is not None:
            disp_net.eval()
            self.template = disp_net.template_joints.double().numpy()
        else:
            self.template = template_joints(hand).double().numpy()
        cube = params.cube
        center = cube.center
        if center is None:
            center = rest_hand_center(hand.v_template.double().numpy(), rest_wrist(hand))
        self.cube_spec = CubeSpec(cube.side, tuple(float(c) for c in center), params.predict.cube_points,
                                  cube.max_wrist_distance)

    def network_joints(self, obj: ObjectPoints, scene: Scene, traj_feature: np.ndarray, name: str,
                       cube: tuple[np.ndarray, np.ndarray] | None = None) -> NetworkJoints:
        """Steps 3-4 on a canonical scene: obj the object's sample (mirrored when the scene
        is), traj_feature (T,252); cube: a precomputed (cube (T,N,6), valid (T,)) input (the
        cached one), else sensed here. Sensor draws are seeded by (seed, name)."""
        p, q = self.params, self.params.predict
        if cube is None:
            cube = cube_input(obj, scene, self.cube_spec, sequence_seed(q.seed, name))
        init = run_init_net(self.init_net, traj_feature, cube[0], cube[1], q.chunk_frames)
        full = init
        if self.disp_net is not None:
            rng = sequence_seed(q.seed, name)
            for _ in range(1 + q.refine_iterations):
                sphere, mask = sphere_input(obj, full, scene, self.template, p.sphere_radius, p.sphere_k, rng)
                full = run_disp_net(self.disp_net, full, sphere, mask, q.window, q.stride)
        return NetworkJoints(init, full)

    def predict(self, traj: Trajectory, mesh: trimesh.Trimesh, name: str = "object") -> Prediction:
        """The whole method on one trajectory and its object's mesh (own frame, metres; for a
        left hand as it is in the left hand's world). ``name`` seeds the object sample."""
        p = self.params
        scene = canonical_scene(traj, p.fps)
        mirrored = traj.side == "left"
        pts, nrm = sample_object(mesh, name, p.cube.sample_points, p.cube.seed)
        obj = ObjectPoints(pts, nrm)
        if mirrored:
            obj = obj.mirrored()
        nearest, _ = nearest_object_points(SurfaceQuery(mesh), scene.wrist_pos, scene.object_rot,
                                           scene.object_transl, mirrored=mirrored)
        feature = trajectory_features(scene.wrist_pos, scene.wrist_rot, nearest)
        joints = self.network_joints(obj, scene, feature, name)
        target = to_world(joints.full, scene.wrist_pos, scene.wrist_rot)
        track = ObjectTrack.from_mesh(mirrored_mesh(mesh) if mirrored else mesh, scene.object_rot, scene.object_transl)
        fit = fit_hand(self.hand, target, p.fit, track)
        return self._at_input_rate(fit, target, to_world(joints.init, scene.wrist_pos, scene.wrist_rot), traj)

    def _at_input_rate(self, fit: FitResult, target: np.ndarray, init: np.ndarray, traj: Trajectory) -> Prediction:
        n = len(target)
        lo, hi, s, _ = resample_weights(n, self.params.fps, traj.fps, n_out=traj.num_frames)
        orient = slerp_axis_angle(fit.global_orient.double().numpy(), lo, hi, s)
        pose = slerp_axis_angle(fit.hand_pose.double().numpy().reshape(n, 15, 3), lo, hi, s).reshape(-1, 45)
        transl = lerp_frames(fit.transl.double().numpy(), lo, hi, s)
        betas = fit.betas.double().numpy()
        dtype = self.hand.v_template.dtype
        with torch.no_grad():
            out = self.hand(torch.as_tensor(orient, dtype=dtype), torch.as_tensor(pose, dtype=dtype),
                            torch.as_tensor(np.broadcast_to(betas, (len(lo), len(betas))).copy(), dtype=dtype),
                            torch.as_tensor(transl, dtype=dtype))
        verts, joints = out.vertices.double().numpy(), out.joints.double().numpy()
        network, initial = lerp_frames(target, lo, hi, s), lerp_frames(init, lo, hi, s)
        faces = self.hand.faces.numpy()
        if traj.side == "left":
            verts, joints, network, initial = (x * MIRROR for x in (verts, joints, network, initial))
            orient, transl = mirror_axis_angle(orient), transl * MIRROR
            pose = mirror_axis_angle(pose.reshape(-1, 15, 3)).reshape(-1, 45)
            faces = faces[:, ::-1].copy()
        return Prediction(joints, verts, faces, orient, pose, betas, transl, network, initial,
                          fit.joint_error_mm, traj.side, traj.fps)
