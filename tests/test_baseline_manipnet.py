"""ManipNet baseline: its sensors against a sphere's analytic distances and a brute-force
grid, the trajectory against a known motion, the skinning and joint rotations against the
hand model, the network's shapes, and a tiny end-to-end run (extract, train, predict)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pandas as pd
import pytest
import torch
import trimesh

from model.baselines import manipnet
from model.baselines.common import BaselineData, SegmentScene
from model.baselines.manipnet.features import (SurfaceProbe, ambient_sensor, chain_rotations,
                                               hand_geometry, pose_sensors, skin_vertices, trajectory_features)
from model.baselines.manipnet.net import ManipNet
from model.predictions import SegmentData
from model.sensor_inputs import Scene
from pipeline.geometry.object_frame import wrist_to_world
from pipeline.geometry.rotations import axis_angle_to_matrix, matrix_to_axis_angle
from pipeline.geometry.sensors import ObjectPoints
from pipeline.hand.layer import HandModel
from tests.analytic_shapes import rot_z, sphere_points as analytic_sphere

CENTRE = np.array([0.02, -0.01, 0.03])    # the sphere's centre in the object's own frame (m)
RADIUS = 0.05


@pytest.fixture(scope="module")
def hand(open_hand):
    return HandModel(open_hand)


@pytest.fixture(scope="module")
def geom(hand):
    return hand_geometry(hand, 100)


def sphere_points(n: int = 20000) -> ObjectPoints:
    """A Fibonacci sample of the sphere (CENTRE, RADIUS)."""
    return analytic_sphere(CENTRE, RADIUS, n)


def sphere_mesh() -> trimesh.Trimesh:
    mesh = trimesh.creation.icosphere(5, RADIUS)
    mesh.apply_translation(CENTRE)
    return mesh


def test_ray_and_point_distances_match_the_sphere():
    probe = SurfaceProbe(sphere_mesh(), sphere_points())
    rng = np.random.default_rng(0)
    u = rng.normal(size=(200, 3))
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    a = rng.uniform(0.02, 0.2, 200)                         # distance from the centre
    q = CENTRE + a[:, None] * u
    # looking at the centre: outside the first hit is a - r away; inside the surface behind is r - a away
    got = probe.ray_distance(q, -u, 0.10, 0.02)
    want = np.where(a > RADIUS, np.minimum(a - RADIUS, 0.10), -np.minimum(RADIUS - a, 0.02))
    np.testing.assert_allclose(got, want, atol=2e-4)
    # looking away from the centre from outside: no hit, the clamp
    outside = a > RADIUS
    np.testing.assert_allclose(probe.ray_distance(q[outside], u[outside], 0.10, 0.02), 0.10)
    # point distances come from the sample (~1.2 mm apart here): within a millimetre, signed
    np.testing.assert_allclose(probe.point_distance(q, 0.10), np.minimum(a - RADIUS, 0.10), atol=1e-3)


def test_ambient_sensor_matches_a_brute_force_grid():
    rng = np.random.default_rng(1)
    obj = sphere_points(3000)
    t = 3
    wrist_rot = axis_angle_to_matrix(rng.normal(size=(t, 3)))
    object_rot = axis_angle_to_matrix(rng.normal(size=(t, 3)))
    object_transl = rng.normal(size=(t, 3)) * 0.01
    centre = np.array([0.01, -0.02, 0.005])
    # the wrist placed so the sphere's centre sits a little off the grid's centre
    world_c = np.einsum("tij,j->ti", object_rot, CENTRE) + object_transl
    wrist_pos = world_c - np.einsum("tij,j->ti", wrist_rot, centre + [0.03, 0.0, -0.02])
    cells, side = 6, 0.12
    got = ambient_sensor(obj, wrist_pos, wrist_rot, object_rot, object_transl, centre, cells, side)
    cell = side / cells
    for f in range(t):
        world = obj.points @ object_rot[f].T + object_transl[f]
        local = (world - wrist_pos[f]) @ wrist_rot[f]                        # wrist frame
        want = np.zeros(cells ** 3)
        for i in range(cells):
            for j in range(cells):
                for k in range(cells):
                    lo = centre - side / 2 + cell * np.array([i, j, k])
                    inside = np.all((local >= lo) & (local < lo + cell), axis=1)
                    if inside.any():
                        d = np.linalg.norm(local[inside] - (lo + cell / 2), axis=1).min()
                        want[(i * cells + j) * cells + k] = 1 - d / cell
        assert (want > 0).sum() > 20
        np.testing.assert_allclose(got[f], want, atol=1e-5)


def test_trajectory_of_a_known_motion():
    t, fps = 40, 30.0
    times = np.arange(t) / fps
    v = np.array([0.1, -0.05, 0.02])
    wrist_pos = np.outer(times, v)
    wrist_rot = np.broadcast_to(rot_z(0.7), (t, 3, 3)).copy()
    omega = 0.9                                               # rad/s about world z
    object_rot = np.stack([rot_z(omega * s) for s in times])
    object_transl = np.broadcast_to([0.2, 0.0, 0.0], (t, 3)).copy()
    feats = trajectory_features(wrist_pos, wrist_rot, object_rot, object_transl, np.zeros(3), fps)
    assert feats.shape == (t, 21, 15)
    r = rot_z(0.7)
    f = 20                                                    # far from both ends
    offsets = np.linspace(-0.5, 0.5, 21)
    np.testing.assert_allclose(feats[f, :, :3], (np.outer(offsets, v)) @ r, atol=1e-6)
    np.testing.assert_allclose(feats[f, :, 3:6], np.broadcast_to([1, 0, 0], (21, 3)), atol=1e-6)
    np.testing.assert_allclose(feats[f, :, 6:9], np.broadcast_to([0, 1, 0], (21, 3)), atol=1e-6)
    np.testing.assert_allclose(feats[f, :, 9:12], np.broadcast_to(([0.2, 0, 0] - wrist_pos[f]) @ r, (21, 3)), atol=1e-6)
    np.testing.assert_allclose(feats[f, :, 12:], np.broadcast_to([0, 0, omega], (21, 3)), atol=1e-6)
    # the first frame's past samples are clamped to the first frame
    np.testing.assert_allclose(feats[0, :11, :3], 0.0, atol=1e-9)
    np.testing.assert_allclose(feats[0, 20, :3], 0.5 * v @ r, atol=1e-6)


def test_hand_geometry_picks_palm_side_vertices(hand, geom):
    assert geom.verts_rest.shape == (100, 3) and geom.weights.shape == (100, 16)
    assert (geom.normals_rest @ geom.palm_dir).min() >= 0.5
    assert abs(geom.palm_dir @ geom.finger_dir) < 1e-9
    # the flexed (mean-pose) fingertips move to the palm side
    with torch.no_grad():
        flat = hand(torch.zeros(1, 3), torch.zeros(1, 45)).joints[0].numpy()
        curled = hand(torch.zeros(1, 3), hand.hands_mean[None].float()).joints[0].numpy()
    assert ((curled[16:] - flat[16:]) @ geom.palm_dir > 0).all()


def test_skinning_and_rotations_match_the_hand_model(hand, geom):
    rng = np.random.default_rng(2)
    pose = rng.normal(size=(3, 45)) * 0.3
    with torch.no_grad():
        out = hand(torch.zeros(3, 3, dtype=torch.float32), torch.tensor(pose, dtype=torch.float32))
    np.testing.assert_allclose(chain_rotations(pose), out.transforms[:, :16, :3, :3].numpy(), atol=1e-5)
    # a rigidly turned rest hand is skinned exactly
    rot = axis_angle_to_matrix(np.array([0.3, -0.5, 0.8]))
    verts, normals = skin_vertices(geom, np.broadcast_to(rot, (16, 3, 3)), geom.joints_rest @ rot.T)
    np.testing.assert_allclose(verts, geom.verts_rest @ rot.T, atol=1e-12)
    np.testing.assert_allclose(normals, geom.normals_rest @ rot.T, atol=1e-9)


def test_pose_sensors_carry_the_hand_to_the_future_wrist(geom):
    probe = SurfaceProbe(sphere_mesh(), sphere_points())
    t = 12
    wrist_rot = np.stack([rot_z(0.05 * i) for i in range(t)])
    wrist_pos = np.array([-0.02, 0.06, 0.03]) + np.outer(np.arange(t), [0.002, -0.001, 0.0])
    object_rot = np.stack([rot_z(-0.03 * i) for i in range(t)])
    object_transl = np.outer(np.arange(t), [0.0, 0.001, 0.0])
    rot = np.broadcast_to(np.eye(3), (2, 16, 3, 3))
    joints = np.broadcast_to(np.r_[geom.joints_rest, geom.joints_rest[:5] * 1.3], (2, 21, 3))
    frames = np.array([[0, 3, 6], [4, 8, 11]])
    rays, dists = pose_sensors(probe, geom, rot, joints, frames, wrist_pos, wrist_rot, object_rot, object_transl,
                               0.10, 0.02, 0.10)
    assert rays.shape == (2, 3, 100) and dists.shape == (2, 3, 21)
    centre = np.einsum("tij,j->ti", object_rot, CENTRE) + object_transl
    world = np.einsum("nkij,npj->nkpi", wrist_rot[frames], joints) + wrist_pos[frames][:, :, None]
    want = np.minimum(np.linalg.norm(world - centre[frames][:, :, None], axis=-1) - RADIUS, 0.10)
    assert (want < 0.10).any() and (want > 0).any()
    np.testing.assert_allclose(dists, want, atol=1e-3)
    assert (rays < 0.10).any()


def test_network_shapes():
    net = ManipNet(159, 315, 1726, 180, encoder=32, layers=2, dropout=0.1)
    y = net(torch.zeros(5, 159), torch.zeros(5, 315), torch.zeros(5, 1726))
    assert y.shape == (5, 180)
    assert manipnet.build(net.config).config == net.config


def synthetic_scene(hand: HandModel, name: str, frames: int, phase: float, points: ObjectPoints,
                    mesh: trimesh.Trimesh, split: str) -> SegmentScene:
    """A wrist drifting and turning near a rotating sphere; the ground truth a smooth
    articulation around the mean pose."""
    t = np.arange(frames)
    wrist_rot = np.stack([rot_z(0.3 + phase + 0.6 * i / 30) for i in t]) @ axis_angle_to_matrix(np.array([0.4, -0.2, 0.1]))
    wrist_pos = np.array([0.0, -0.09, 0.0]) + np.outer(t / 30, [0.04, 0.02, -0.01])
    object_rot = np.stack([rot_z(-0.2 * i / 30 + phase) for i in t])
    object_transl = np.outer(t / 30, [0.0, 0.01, 0.0])
    hand_pose = hand.hands_mean.double().numpy()[None] + 0.3 * np.sin(2 * np.pi * t[:, None] / 40 + phase + np.arange(45) / 7)
    orient = matrix_to_axis_angle(wrist_rot)
    with torch.no_grad():
        out = hand(torch.as_tensor(orient, dtype=torch.float32), torch.as_tensor(hand_pose, dtype=torch.float32))
    joints = out.joints.double().numpy()
    joints_local = np.einsum("tji,tkj->tki", wrist_rot, joints - joints[:, :1])
    data = SegmentData(name, Scene(wrist_pos, wrist_rot, object_rot, object_transl), np.zeros((frames, 252), np.float32),
                       joints_local.astype(np.float32), orient, hand_pose, wrist_pos - joints[:, 0], None, None)
    seq = pd.Series({"sequence": name, "object": "sphere", "mirrored": False, "split": split})
    return SegmentScene(seq, data, mesh, points)


def test_tiny_end_to_end(hand, tmp_path, one_torch_thread):
    points, mesh = sphere_points(4000), sphere_mesh()
    p = dataclasses.replace(manipnet.Params(), encoder=32, layers=1, dropout=0.0, pose_noise=0.0, epochs=25,
                            batch_size=16, lr=3e-3, threads=1, warmup_steps=2)
    train = [synthetic_scene(hand, f"train{i}", 24, 0.5 * i, points, mesh, "train") for i in range(2)]
    val = synthetic_scene(hand, "val0", 20, 2.0, points, mesh, "val")
    train_feats = [manipnet.extract(s, hand, p) for s in train]
    val_feats = manipnet.extract(val, hand, p)
    assert {"joints", "rot6d", "rays", "dists"} <= set(train_feats[0])
    assert set(val_feats) == {"trajectory", "ambient"}           # held out: no ground truth in its features
    assert all(v.dtype == np.float32 and len(v) == 24 for v in train_feats[0].values())
    data = BaselineData(hand, list(zip(train, train_feats)), [(val, val_feats)])
    model, history = manipnet.train(data, p, tmp_path / "run", tmp_path / "live")
    assert len(history) == p.epochs
    assert history[-1]["train/loss"] < 0.3 * history[0]["train/loss"]    # it fits the tiny set
    joints = manipnet.predict(model, val, val_feats, hand, p)
    assert joints.shape == (20, 21, 3) and np.isfinite(joints).all()
    # the wrist joint is the given wrist; the rest is a hand-sized shape around it
    np.testing.assert_allclose(joints[:, 0], val.data.scene.wrist_pos, atol=1e-9)
    local = np.einsum("tji,tkj->tki", val.data.scene.wrist_rot, joints - joints[:, :1])
    assert 0.05 < np.linalg.norm(local, axis=-1).max() < 0.3
    truth = wrist_to_world(val.data.joints_local, val.data.scene.wrist_pos, val.data.scene.wrist_rot)
    assert np.linalg.norm(joints - truth, axis=-1).mean() < 0.05
