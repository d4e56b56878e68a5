"""Inference on one trajectory: resampling and mirroring, windowed displacement, the whole
method with networks of known output recovering a known hand at the input's rate, and the
fit's penetration term seeing the object where the input puts it."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import torch
import trimesh

from model.disp_net import rotate_to_wrist_frame
from model.baseline import mean_pose_parameters
from model.inference_params import FitParams, InferenceParams
from model.network_runners import run_disp_net, window_plan
from model.predictor import GearsPredictor
from model.sensor_inputs import canonical_scene
from model.trajectory import Trajectory, TrajectoryInputError, read_trajectory_file
from pipeline.data.records import DataFormatError
from pipeline.geometry.rotations import axis_angle_to_matrix, mirror_axis_angle
from pipeline.hand.ik import analytic_ik
from pipeline.hand.layer import HandModel
from tests.oracle_models import oracle_init_net, oracle_settings, zero_disp_net
from tests.penetration_cases import cutting_box, max_depth_mm


pytestmark = pytest.mark.usefixtures("one_torch_thread")


POSE = np.linspace(-0.3, 0.5, 45) * np.tile([0.2, 0.1, 1.0], 15)   # a moderate grasp-like articulation
BETAS = np.linspace(-0.8, 0.8, 10)
# the fit the known answers assume: a weak shape prior (the known hand's shape is far from the
# mean) and no penetration term unless a test sets one
KNOWN_FIT = FitParams(betas=0.01, penetration=0.0)


def known_hand(open_hand, side: str, frames: int = 61, fps: float = 60.0):
    """A hand of fixed pose and shape moving linearly and turning about a fixed axis at a
    constant rate (both exact under linear / SLERP resampling), beside a box; returns
    (trajectory, box mesh, ground-truth vertices, joints, the right hand's local joints)."""
    hand = HandModel(open_hand, side=side, dtype=torch.float64)
    t = np.arange(frames)[:, None] / fps
    orient = np.array([0.3, -0.2, 1.2]) + t * np.array([0.0, 0.0, 0.8])
    transl = np.array([0.12, 0.0, 0.03]) + t * np.array([-0.05, 0.02, 0.0])
    pose = np.tile(POSE, (frames, 1))
    if side == "left":
        pose = mirror_axis_angle(pose.reshape(frames, 15, 3)).reshape(frames, 45)
    with torch.no_grad():
        out = hand(torch.as_tensor(orient), torch.as_tensor(pose), torch.as_tensor(np.tile(BETAS, (frames, 1))),
                   torch.as_tensor(transl))
    verts, joints = out.vertices.numpy(), out.joints.numpy()
    rot = axis_angle_to_matrix(orient)
    local = np.einsum("tji,tkj->tki", rot, joints - joints[:, :1])[0]
    if side == "left":
        local = local * np.array([-1.0, 1.0, 1.0])   # the right hand's canonical joints
    obj_rot = axis_angle_to_matrix(np.tile([0.0, 0.1, 0.2], (frames, 1)))
    traj = Trajectory(joints[:, 0], orient, np.tile([0.05, 0.0, 0.0], (frames, 1)), obj_rot, fps, side)
    return traj, trimesh.creation.box((0.06, 0.06, 0.06)), verts, joints, local


@pytest.mark.parametrize("side", ["right", "left"])
def test_known_networks_recover_the_hand_at_the_input_rate(open_hand, open_hand_path, side):
    traj, mesh, gt_v, gt_j, local = known_hand(open_hand, side)
    hand = HandModel(open_hand)
    init, disp = oracle_init_net(local), zero_disp_net(hand)
    pred = GearsPredictor(init, disp, hand, oracle_settings(init, disp, open_hand_path),
                          InferenceParams(fit=KNOWN_FIT)).predict(traj, mesh, "box")
    assert pred.joints.shape == gt_j.shape and pred.vertices.shape == gt_v.shape
    assert pred.global_orient.shape == (61, 3) and pred.hand_pose.shape == (61, 45)
    assert pred.betas.shape == (10,) and pred.transl.shape == (61, 3)
    # the networks' joints are the known hand's: exactly at the 30 fps frames, and linearly
    # interpolated between them (a chord of the turn: micrometres off) at the others
    np.testing.assert_allclose(pred.network_joints[::2], gt_j[::2], atol=2e-6)
    np.testing.assert_allclose(pred.network_joints, gt_j, atol=5e-5)
    err = np.linalg.norm(pred.joints - gt_j, axis=-1) * 1e3
    assert err.mean() < 0.5 and err.max() < 1.5, (err.mean(), err.max())
    assert np.linalg.norm(pred.vertices - gt_v, axis=-1).mean() * 1e3 < 3.0
    # the returned parameters rebuild the returned mesh with the input side's hand model
    side_hand = HandModel(open_hand, side=side, dtype=torch.float64)
    with torch.no_grad():
        rebuilt = side_hand(torch.as_tensor(pred.global_orient), torch.as_tensor(pred.hand_pose),
                            torch.as_tensor(np.tile(pred.betas, (61, 1))), torch.as_tensor(pred.transl))
    np.testing.assert_allclose(rebuilt.vertices.numpy(), pred.vertices, atol=1e-5)
    # faces keep the outward winding: the mesh's signed volume is positive
    assert trimesh.Trimesh(pred.vertices[0], pred.faces, process=False).volume > 0


@pytest.mark.parametrize("side", ["right", "left"])
def test_the_fit_keeps_the_hand_out_of_the_object_on_either_side(open_hand, open_hand_path, side):
    """The box (off its own origin, so a left hand's mirrored object differs from the
    unmirrored one) cuts 4 mm into the known hand; the penetration term must find it
    where the input puts it, in the input side's world."""
    traj, _, gt_v, _, local = known_hand(open_hand, side, frames=21, fps=30.0)
    mesh, rot, trans = cutting_box(gt_v, depth=0.004, seed=1, offset=(0.04, 0.03, -0.02))
    traj = dataclasses.replace(traj, object_transl=trans, object_rot=rot)
    hand = HandModel(open_hand)
    init, disp = oracle_init_net(local), zero_disp_net(hand)
    settings = oracle_settings(init, disp, open_hand_path)
    depth = {}
    for weight in (0.0, 30.0):
        params = InferenceParams(fit=dataclasses.replace(KNOWN_FIT, penetration=weight))
        pred = GearsPredictor(init, disp, hand, settings, params).predict(traj, mesh, "box")
        depth[weight] = max_depth_mm(mesh, rot, trans, pred.vertices)
    assert depth[0.0] > 3.0 and depth[30.0] < 0.5 * depth[0.0], depth


def test_canonical_scene_resamples_and_mirrors(open_hand):
    traj, *_ = known_hand(open_hand, "left", frames=61, fps=60.0)
    scene = canonical_scene(traj, 30.0)
    assert len(scene.wrist_pos) == 31
    m = np.array([-1.0, 1.0, 1.0])
    np.testing.assert_allclose(scene.wrist_pos, traj.wrist_pos[::2] * m, atol=1e-12)
    np.testing.assert_allclose(scene.wrist_rot, axis_angle_to_matrix(mirror_axis_angle(traj.wrist_orient[::2])),
                               atol=1e-9)
    np.testing.assert_allclose(scene.object_rot, m[:, None] * traj.object_rot[::2] * m[None, :], atol=1e-9)
    np.testing.assert_allclose(scene.object_transl, traj.object_transl[::2] * m, atol=1e-12)


def test_window_plan_covers_every_frame():
    assert window_plan(20, 30, 15) == [(0, 20)]
    assert window_plan(30, 30, 15) == [(0, 30)]
    assert window_plan(47, 30, 15) == [(0, 30), (15, 30), (17, 30)]


def test_windowed_displacement_is_the_constant_offset_on_every_frame(open_hand):
    """A network whose output is a constant d in the template frame displaces joint k by
    G_pa(k) d whatever window (or windows, averaged) holds the frame."""
    hand = HandModel(open_hand)
    net = zero_disp_net(hand, bias=[0.004, -0.002, 0.001])
    g = torch.Generator().manual_seed(3)
    init = (net.template_joints + torch.randn(47, 21, 3, generator=g) * 0.004).numpy()
    init[:, 0] = 0
    sphere = np.zeros((47, 21, 8, 6), np.float32)
    mask = np.zeros((47, 21, 8), bool)
    got = run_disp_net(net, init, sphere, mask, window=30, stride=15)
    rot = analytic_ik(torch.as_tensor(init), net.template_joints).global_rotations
    expected = init + rotate_to_wrist_frame(torch.tensor([0.004, -0.002, 0.001]).expand(47, 21, 3), rot).numpy()
    np.testing.assert_allclose(got, expected, atol=1e-6)


def test_mean_pose_baseline_sits_at_the_wrist(open_hand):
    hand = HandModel(open_hand, dtype=torch.float64)
    wrist = np.array([[0.1, 0.2, 0.3], [0.0, -0.1, 0.05]])
    orient = np.array([[0.0, 0.0, 0.0], [1.0, -0.5, 0.2]])
    go, pose, betas, transl = mean_pose_parameters(hand, POSE, wrist, orient)
    with torch.no_grad():
        out = hand(*(torch.as_tensor(x) for x in (go, pose, np.tile(betas, (2, 1)), transl)))
    np.testing.assert_allclose(out.joints[:, 0].numpy(), wrist, atol=1e-12)
    np.testing.assert_allclose(out.full_pose[:, 3:].numpy(), np.tile(POSE, (2, 1)))


def test_bad_trajectories_are_refused(tmp_path):
    t = 5
    good = {"wrist_transl": np.zeros((t, 3)), "wrist_orient": np.zeros((t, 3)), "object_transl": np.zeros((t, 3)),
            "object_orient": np.zeros((t, 3)), "fps": 30.0}
    path = tmp_path / "traj.npz"
    np.savez(path, **good)
    assert read_trajectory_file(path).num_frames == t
    cases = {"object_transl": np.zeros((t + 1, 3)), "wrist_orient": np.full((t, 3), np.nan), "fps": -1.0}
    for key, value in cases.items():
        np.savez(path, **{**good, key: value})
        with pytest.raises(DataFormatError, match=str(path)):
            read_trajectory_file(path)
    np.savez(path, **{k: v for k, v in good.items() if k != "fps"})
    with pytest.raises(DataFormatError, match="missing key 'fps'"):
        read_trajectory_file(path)
    with pytest.raises(TrajectoryInputError, match="side"):
        Trajectory(good["wrist_transl"], good["wrist_orient"], good["object_transl"], np.tile(np.eye(3), (t, 1, 1)),
                   30.0, "both")
