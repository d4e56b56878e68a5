"""GEARS on one trajectory: from a wrist and an object trajectory and the object's mesh to
a MANO hand sequence (:class:`GearsPredictor`).

Steps (:meth:`GearsPredictor.predict`):

1. resample the inputs to the model's rate (linear for positions, SLERP for rotations)
   and, for a left hand, mirror the world to the right (x -> -x, as the frames stage does;
   the object is mirrored in its own frame) (:func:`model.sensor_inputs.canonical_scene`);
2. the object's dense sample (:func:`pipeline.data.sensor_cache.sample_object`, seeded by
   its name) indexed as :class:`ObjectPoints`; the 252-value trajectory feature from the
   exact nearest surface points (:class:`ObjectField`);
3. the cube sensor in the wrist frame -> the Joint Initialization Network -> initialized
   joints (wrist frame);
4. the sphere sensor at the initialized joints, in their template frames (analytic IK
   against the displacement network's template joints) -> the Joint Displacement Network
   over windows (overlapping windows averaged); ``refine_iterations`` more rounds re-sense
   at the refined joints and run the network again;
5. world joints -> :func:`model.fit_mano.fit_mano` (one shape, per-frame pose);
6. the fitted parameters back at the input's frame rate (SLERP / linear), the mesh and
   joints rebuilt from them, and mirrored back for a left hand.

The frame rate and the sensors' settings are the networks' own (:class:`SensorSettings`,
from their model files); only the run-time choices come from :class:`InferenceParams`.
Units: metres, radians.
"""

from __future__ import annotations

import copy
import dataclasses
from dataclasses import dataclass

import numpy as np
import torch
import trimesh

from model.device import resolve_device
from model.disp_net import JointDisplacementNet, template_joints
from model.fit_mano import FitResult, ObjectTrack, fit_mano
from model.inference_params import FitParams, InferenceParams
from model.init_net import JointInitNet
from model.model_inputs import SensorSettings
from model.network_runners import NetworkJoints, run_disp_net, run_init_net
from model.sensor_inputs import Scene, canonical_scene, cube_input, sphere_input
from model.trajectory import Trajectory, TrajectoryInputError
from pipeline.data.frames import sequence_seed
from pipeline.data.sensor_cache import sample_object
from pipeline.geometry.mirror import MIRROR, mirrored_mesh
from pipeline.geometry.object_field import ObjectField
from pipeline.geometry.object_frame import wrist_to_world
from pipeline.geometry.resample import lerp_frames, resample_weights, slerp_axis_angle
from pipeline.geometry.rotations import mirror_axis_angle
from pipeline.geometry.sensors import CubeSpec, ObjectPoints
from pipeline.geometry.trajectory_feature import nearest_object_points, trajectory_features
from pipeline.hand.layer import HandModel


def fit_hand(hand: HandModel, joints_world: np.ndarray, fit: FitParams = FitParams(),
             obj: ObjectTrack | None = None, betas: np.ndarray | None = None) -> FitResult:
    """MANO fit (one shape, per-frame pose) of ``hand`` to joints (T,21,3), metres; ``obj``:
    the object in the same world, for the penetration term (``fit.penetration``); ``betas``
    (S,): the subject's shape, held fixed (None: fitted). Runs on ``fit.device``; the result's
    tensors are on the CPU."""
    device = resolve_device(fit.device, "fit_mano")
    if device.type != "cpu":
        hand = copy.deepcopy(hand).to(device)
    dtype = hand.v_template.dtype
    shape = None if betas is None else torch.as_tensor(np.asarray(betas), dtype=dtype, device=hand.v_template.device)
    result = fit_mano(hand, torch.as_tensor(joints_world, dtype=dtype), fit.weights,
                      iterations=fit.iterations, obj=obj, penetration_steps=fit.penetration_steps, betas=shape)
    if device.type == "cpu":
        return result
    return dataclasses.replace(result, **{f.name: getattr(result, f.name).cpu() for f in dataclasses.fields(result)
                                          if isinstance(getattr(result, f.name), torch.Tensor)})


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


class GearsPredictor:
    """The trained method: initializer, displacement network (None: the "w/o displacement"
    variant), a right-hand :class:`HandModel` (full pose, flat_hand_mean) for the fit, the
    networks' sensor settings and the run-time params."""

    def __init__(self, init_net: JointInitNet, disp_net: JointDisplacementNet | None, hand: HandModel,
                 sensors: SensorSettings, params: InferenceParams = InferenceParams()) -> None:
        if hand.side != "right":
            raise ValueError("GearsPredictor needs the right-hand model (left hands are mirrored)")
        if disp_net is not None and sensors.sphere_k is None:
            raise ValueError("a displacement network needs the sphere sensor's settings")
        self.init_net, self.disp_net, self.hand = init_net.eval(), disp_net, hand
        self.sensors, self.params = sensors, params
        if disp_net is not None:
            disp_net.eval()
            self.template = disp_net.template_joints.double().cpu().numpy()
        else:
            self.template = template_joints(hand).double().numpy()
        cube = sensors.cube
        self.cube_spec = CubeSpec(cube.side, tuple(cube.center), cube.points, cube.max_wrist_distance)

    def network_joints(self, obj: ObjectPoints, scene: Scene, traj_feature: np.ndarray, name: str,
                       cube: tuple[np.ndarray, np.ndarray] | None = None,
                       betas: np.ndarray | None = None) -> NetworkJoints:
        """Steps 3-4 on a canonical scene: obj the object's sample (mirrored when the scene
        is), traj_feature (T,252); cube: a precomputed (cube (T,N,6), valid (T,)) input (the
        cached one), else sensed here; betas (S,): the subject's shape, for an initializer
        that reads it (None: unknown). Sensor draws are seeded by (seed, name)."""
        s, q = self.sensors, self.params.predict
        if cube is None:
            cube = cube_input(obj, scene, self.cube_spec, sequence_seed(q.seed, name))
        init = run_init_net(self.init_net, traj_feature, cube[0], cube[1], q.chunk_frames, betas)
        full = init
        if self.disp_net is not None:
            rng = sequence_seed(q.seed, name)
            for _ in range(1 + q.refine_iterations):
                sphere, mask = sphere_input(obj, full, scene, self.template, s.sphere_radius, s.sphere_k, rng)
                full = run_disp_net(self.disp_net, full, sphere, mask, q.window, q.stride)
        return NetworkJoints(init, full)

    def predict(self, traj: Trajectory, mesh: trimesh.Trimesh, name: str = "object") -> Prediction:
        """The whole method on one trajectory and its object's mesh (own frame, metres; for a
        left hand as it is in the left hand's world). ``name`` seeds the object sample. The
        trajectory's ``betas``, when given, are the fit's shape (held fixed; a left hand's are
        those of the mirrored right model, as MANO's left hand shares the right one's shape)
        and the initializer's shape input when it has one."""
        if traj.betas is not None and len(traj.betas) != self.hand.num_betas:
            raise TrajectoryInputError(f"betas has {len(traj.betas)} values, the hand model has {self.hand.num_betas}")
        s = self.sensors
        scene = canonical_scene(traj, s.fps)
        mirrored = traj.side == "left"
        pts, nrm = sample_object(mesh, name, s.sample_points, s.sample_seed)
        obj = ObjectPoints(pts, nrm)
        if mirrored:
            obj = obj.mirrored()
        nearest, _ = nearest_object_points(ObjectField(mesh), scene.wrist_pos, scene.object_rot,
                                           scene.object_transl, mirrored=mirrored)
        feature = trajectory_features(scene.wrist_pos, scene.wrist_rot, nearest)
        joints = self.network_joints(obj, scene, feature, name, betas=traj.betas)
        target = wrist_to_world(joints.full, scene.wrist_pos, scene.wrist_rot)
        track = ObjectTrack.from_mesh(mirrored_mesh(mesh) if mirrored else mesh, scene.object_rot, scene.object_transl)
        fit = fit_hand(self.hand, target, self.params.fit, track, traj.betas)
        return self._at_input_rate(fit, target, wrist_to_world(joints.init, scene.wrist_pos, scene.wrist_rot), traj)

    def _at_input_rate(self, fit: FitResult, target: np.ndarray, init: np.ndarray, traj: Trajectory) -> Prediction:
        n = len(target)
        lo, hi, s, _ = resample_weights(n, self.sensors.fps, traj.fps, n_out=traj.num_frames)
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
