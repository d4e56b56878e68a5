"""GRIP baseline: its features against a sphere's analytic distances, the networks' shapes and
the posing of a vertex subset, and a tiny end-to-end run (extract, train, predict)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pandas as pd
import pytest
import torch
import trimesh
from scipy.spatial.distance import cdist

from model.baselines import grip
from model.baselines.common import BaselineData, SegmentScene
from model.baselines.grip.features import farthest_point_order, mean_hand
from model.baselines.grip import net as grip_net
from model.baselines.grip.net import GripNet, HandSubset
from model.predictions import SegmentData
from model.sensor_inputs import Scene
from pipeline.geometry.rotations import axis_angle_to_matrix, matrix_to_axis_angle
from pipeline.geometry.sensors import ObjectPoints
from pipeline.hand.layer import HandModel
from pipeline.hand.open_hand.build import OpenHandParams, build_open_hand
from tests.analytic_shapes import rot_z, sphere_points as analytic_sphere

CENTRE = np.array([0.02, -0.01, 0.03])    # the sphere's centre in the object's own frame (m)
RADIUS = 0.05


@pytest.fixture(scope="module")
def hand_data():
    """A coarser open hand (~1100 vertices) than the default: quick to build, the same kind of model."""
    return build_open_hand(OpenHandParams(pitch=0.007, pose_samples=300))


@pytest.fixture(scope="module")
def hand(hand_data):
    return HandModel(hand_data)


def sphere_points(n: int = 40000) -> ObjectPoints:
    """A Fibonacci sample of the sphere (CENTRE, RADIUS): ~0.9 mm apart."""
    return analytic_sphere(CENTRE, RADIUS, n)


def synthetic_scene(hand: HandModel, name: str, frames: int, phase: float, points: ObjectPoints) -> SegmentScene:
    """A wrist moving at a constant velocity and turning about z near a rotating, drifting
    sphere; the ground truth a smooth articulation around the mean pose."""
    t = np.arange(frames)
    wrist_rot = np.stack([rot_z(0.3 + phase + 0.6 * i / 30) for i in t]) @ axis_angle_to_matrix(np.array([0.4, -0.2, 0.1]))
    wrist_pos = np.array([0.0, -0.09, 0.0]) + np.outer(t / 30, [0.04, 0.02, -0.01])
    object_rot = np.stack([rot_z(-0.2 * i / 30 + phase) for i in t])
    object_transl = np.outer(t / 30, [0.0, 0.01, 0.0])
    hand_pose = (hand.hands_mean.double().numpy()[None]
                 + 0.3 * np.sin(2 * np.pi * t[:, None] / 40 + phase + np.arange(45) / 7))
    orient = matrix_to_axis_angle(wrist_rot)
    with torch.no_grad():
        out = hand(torch.as_tensor(orient, dtype=torch.float32), torch.as_tensor(hand_pose, dtype=torch.float32))
    joints = out.joints.double().numpy()
    transl = wrist_pos - joints[:, 0]
    joints_local = np.einsum("tji,tkj->tki", wrist_rot, joints - joints[:, :1])
    data = SegmentData(name, Scene(wrist_pos, wrist_rot, object_rot, object_transl), np.zeros((frames, 252), np.float32),
                       joints_local.astype(np.float32), orient, hand_pose, transl, None, None)
    seq = pd.Series({"sequence": name, "object": "sphere", "mirrored": False})
    return SegmentScene(seq, data, trimesh.creation.icosphere(3, RADIUS), points)


def sphere_distance(scene: SegmentScene, local: np.ndarray) -> np.ndarray:
    """Exact distance (T,P) of wrist-frame points local (P,3) to the sphere, per frame."""
    s = scene.data.scene
    world = np.einsum("tij,pj->tpi", s.wrist_rot, local) + s.wrist_pos[:, None]
    centre = np.einsum("tij,j->ti", s.object_rot, CENTRE) + s.object_transl
    return np.abs(np.linalg.norm(world - centre[:, None], axis=-1) - RADIUS)


def test_bps_basis_is_a_uniform_palm_side_half_ball(hand):
    p = grip.Params()
    basis = grip.bps_basis(hand, p)
    with torch.no_grad():
        out = hand(torch.zeros(1, 3), hand.hands_mean[None])
    joints = (out.joints[0] - out.joints[0, 0]).double().numpy()
    offset = basis - joints[4]
    r = np.linalg.norm(offset, axis=1)
    assert basis.shape == (256, 3) and r.max() <= p.bps_radius
    assert abs(r.mean() - 0.75 * p.bps_radius) < 0.05 * p.bps_radius       # uniform ball: E|x| = 3r/4
    # the half ball's axis points where the mean hand's fingertips curl to, away from the back of the hand
    axis = offset.mean(0) / np.linalg.norm(offset.mean(0))
    assert abs(np.linalg.norm(offset.mean(0)) - 3 / 8 * p.bps_radius) < 0.05 * p.bps_radius   # half ball's centroid
    assert np.dot(joints[16:21].mean(0) - joints[[0, 1, 4, 7, 10]].mean(0), axis) > 0.01
    np.testing.assert_array_equal(basis, grip.bps_basis(hand, p))           # deterministic


def test_farthest_point_order_covers_the_hand(hand):
    verts = mean_hand(hand)[0]
    ids = farthest_point_order(verts, 99)
    chosen = verts[ids]
    assert len(set(ids.tolist())) == 99
    gaps = np.linalg.norm(chosen[:, None] - chosen[None], axis=-1) + np.eye(99)
    cover = np.linalg.norm(verts[:, None] - chosen[None], axis=-1).min(1).max()
    assert cover <= gaps.min() + 1e-12          # greedy FPS: no vertex is farther from the set than its spacing
    np.testing.assert_array_equal(ids[:50], farthest_point_order(verts, 50))   # prefixes nest


def test_features_match_the_sphere_analytically(hand):
    points = sphere_points()
    scene = synthetic_scene(hand, "a", 25, 0.0, points)
    p = grip.Params(object_points=len(points))          # the whole (dense) sample: near-exact distances
    f = grip.extract(scene, hand, p)
    assert {k: v.shape for k, v in f.items()} == {"bps": (25, 256), "verts": (25, 99), "dist_mean": (25, 10),
                                                  "dist_vel": (25, 10), "wrist": (25, 18)}
    d_bps = sphere_distance(scene, grip.bps_basis(hand, p))
    np.testing.assert_allclose(-np.log(f["bps"]) / 5, d_bps, atol=1.5e-3)
    # the mean-pose hand's vertices, posed by the hand model at the world wrist (an independent path)
    s = scene.data.scene
    ids = grip.vertex_order(hand, p.n_field)
    with torch.no_grad():
        out = hand(torch.as_tensor(matrix_to_axis_angle(s.wrist_rot), dtype=torch.float32),
                   hand.hands_mean.expand(25, 45))
    world = (out.vertices - out.joints[:, :1]).double().numpy()[:, ids] + s.wrist_pos[:, None]
    centre = np.einsum("tij,j->ti", s.object_rot, CENTRE) + s.object_transl
    d_verts = np.abs(np.linalg.norm(world - centre[:, None], axis=-1) - RADIUS)
    assert d_verts.min() < 0.05                                              # the hand is near the sphere
    np.testing.assert_allclose(-np.log(f["verts"].astype(np.float64)) / 50, d_verts, atol=1.5e-3)
    mean = d_verts.mean(1)
    np.testing.assert_allclose(f["dist_mean"][:, 0], mean, atol=1.5e-3)
    np.testing.assert_allclose(f["dist_mean"][5, 3], mean[8], atol=1.5e-3)
    np.testing.assert_allclose(f["dist_mean"][-1], np.full(10, mean[-1]), atol=1.5e-3)    # past the end: the last
    np.testing.assert_allclose(f["dist_vel"][:, :9], np.diff(f["dist_mean"], axis=1) * 30, atol=1e-4)
    # wrist: the object's pose in the wrist frame, then the wrist's motion per frame
    rel = np.swapaxes(s.wrist_rot, 1, 2) @ s.object_rot
    np.testing.assert_allclose(f["wrist"][:, :6], rel[:, :2].reshape(25, 6), atol=1e-6)
    np.testing.assert_allclose(f["wrist"][:, 6:9], np.einsum("tji,tj->ti", s.wrist_rot, s.object_transl - s.wrist_pos),
                               atol=1e-6)
    step = np.swapaxes(s.wrist_rot[0], 0, 1) @ rot_z(0.6 / 30) @ s.wrist_rot[0]   # a 0.02 rad turn about world z
    np.testing.assert_allclose(f["wrist"][:, 9:15], np.broadcast_to(step[:2].reshape(6), (25, 6)), atol=1e-6)
    velocity = np.einsum("tji,j->ti", s.wrist_rot, [0.04, 0.02, -0.01])
    velocity[-1] = velocity[-2]                                   # the last frame repeats its predecessor's motion
    np.testing.assert_allclose(f["wrist"][:, 15:], velocity, atol=1e-5)


def test_distances_are_to_the_first_object_points(hand):
    points = sphere_points(6000)
    scene = synthetic_scene(hand, "a", 4, 0.0, points)
    p = grip.Params()
    f = grip.extract(scene, hand, p)
    s = scene.data.scene
    world = np.einsum("tij,pj->tpi", s.wrist_rot, grip.bps_basis(hand, p)) + s.wrist_pos[:, None]
    def brute(n: int) -> np.ndarray:    # (T,256) distances to the first n sample points at the object's pose
        sample = np.einsum("tij,nj->tni", s.object_rot, points.points[:n]) + s.object_transl[:, None]
        return np.stack([cdist(w, q).min(1) for w, q in zip(world, sample)])

    np.testing.assert_allclose(f["bps"], np.exp(-5 * brute(p.object_points)), rtol=1e-5)
    assert (brute(len(points)) < brute(p.object_points) - 1e-4).any()     # not the whole sample


def test_hand_subset_poses_like_the_hand_model(hand_data, one_torch_thread):
    rng = np.random.default_rng(0)     # pose correctives too (the open hand has none)
    hand = HandModel(dataclasses.replace(hand_data, posedirs=rng.normal(0, 1e-3, hand_data.posedirs.shape)))
    ids = grip.vertex_order(hand, 64)
    sub = HandSubset.of(hand, ids)
    aa = torch.randn(4, 45, generator=torch.Generator().manual_seed(0)) * 0.4
    out = hand(torch.zeros(4, 3), aa)
    v = sub.vertices(axis_angle_to_matrix(aa.reshape(4, 15, 3)))
    torch.testing.assert_close(v, out.vertices[:, ids] - out.joints[:, :1], atol=1e-6, rtol=0)
    joints = HandSubset.of(hand, hand.tip_vertex_ids.numpy()).joints(axis_angle_to_matrix(aa.reshape(4, 15, 3)))
    torch.testing.assert_close(joints, out.joints - out.joints[:, :1], atol=1e-6, rtol=0)


def test_network_shapes_and_window_reading(one_torch_thread):
    torch.manual_seed(0)
    net = GripNet(in_dim=40, width=32, latent=8, cnet_blocks=1, n_field=7, dropout=0.0, rnet_verts=5,
                  rnet_width=16, rnet_blocks=1)
    for param in net.cnet.pose_head.parameters():     # break the zero start, so the heads depend on the input
        torch.nn.init.normal_(param, std=0.1)
    net.eval()
    x = torch.randn(3, 12, 40)
    pose, field = net.cnet(x)
    assert pose.shape == (3, 12, 15, 6) and field.shape == (3, 12, 7)
    assert ((field > 0) & (field < 1)).all()
    refined = net.rnet(pose[:, 0], torch.rand(3, 5))
    assert refined.shape == (3, 15, 6)
    torch.testing.assert_close(refined, pose[:, 0])                  # RNet starts as the identity
    assert net.config == build_config(net)
    # frame t's prediction is position 1 of the window [t-1, t, ...] (clamped at the start)
    seq = torch.randn(20, 40)
    per_frame = grip.cnet_frames(net.cnet, seq)
    for t in (0, 1, 7, 19):
        window = seq[torch.clamp(torch.arange(t - 1, t + 11), 0, 19)][None]
        torch.testing.assert_close(per_frame[t], net.cnet(window)[0][0, 1], atol=1e-5, rtol=1e-5)


def build_config(net):
    return grip.build(net.config).config


def test_tiny_end_to_end(hand, tmp_path, one_torch_thread):
    points = sphere_points(8000)
    train = [synthetic_scene(hand, f"t{i}", 48, 0.7 * i, points) for i in range(3)]
    val = [synthetic_scene(hand, "v0", 36, 0.35, points)]
    p = dataclasses.replace(grip.Params(), width=64, latent=16, cnet_blocks=1, rnet_width=64, rnet_blocks=1,
                            cnet_epochs=6, rnet_epochs=2, batch_size=8, rnet_batch_size=32, train_stride=3,
                            lr=3e-3, threads=1)
    data = BaselineData(hand, [(s, grip.extract(s, hand, p)) for s in train], [(s, grip.extract(s, hand, p)) for s in val])
    model, history = grip.train(data, p, tmp_path / "run", tmp_path / "live")
    cnet = [h["train/loss"] for h in history if h["stage"] == "cnet"]
    assert len(cnet) == 6 and len(history) == 8 and all("val/loss" in h for h in history)
    assert cnet[-1] < 0.7 * cnet[0]
    rebuilt = grip.build(model.config)
    rebuilt.load_state_dict(model.state_dict())
    scene, features = data.val[0]
    joints = grip.predict(rebuilt.eval(), scene, features, hand, p)
    assert joints.shape == (36, 21, 3) and np.isfinite(joints).all()
    np.testing.assert_allclose(joints[:, 0], scene.data.scene.wrist_pos, atol=1e-5)    # the wrist where given
    np.testing.assert_allclose(joints, grip.predict(model, scene, features, hand, p), atol=1e-6)
    # the same joints as the hand model posed with the wrist's rotation as its global orientation
    pose, _, near = grip.rnet_inputs(model.cnet, scene, grip.stack_features(features),
                                     HandSubset.of(hand, grip.vertex_order(hand, p.loss_verts)), p)
    with torch.no_grad():
        rot = grip_net.pose_matrices(model.rnet(pose, near))
        out = hand(torch.as_tensor(matrix_to_axis_angle(scene.data.scene.wrist_rot), dtype=torch.float32),
                   matrix_to_axis_angle(rot).reshape(-1, 45))
    expected = (out.joints - out.joints[:, :1]).double().numpy() + scene.data.scene.wrist_pos[:, None]
    np.testing.assert_allclose(joints, expected, atol=2e-5)
