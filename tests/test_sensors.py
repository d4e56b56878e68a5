"""Cube and sphere sensors against brute-force answers computed independently with numpy."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh
from scipy.spatial.transform import Rotation

from pipeline.geometry.sensors import CubeSpec, ObjectPoints, cube_sensor, points_in_frame, sphere_sensor


def _object(n=6000, seed=0):
    rng = np.random.default_rng(seed)
    pts = rng.uniform(-0.08, 0.08, size=(n, 3))
    nrm = rng.normal(size=(n, 3))
    return ObjectPoints(pts, nrm / np.linalg.norm(nrm, axis=1, keepdims=True))


def _poses(t, seed=1):
    rng = np.random.default_rng(seed)
    wrist_rot = Rotation.random(t, random_state=seed).as_matrix()
    obj_rot = Rotation.random(t, random_state=seed + 1).as_matrix()
    obj_t = rng.normal(size=(t, 3)) * 0.3
    # wrist near the object: object frame offset, mapped to the world
    w_local = rng.uniform(-0.06, 0.06, size=(t, 3))
    wrist_pos = np.einsum("tij,tj->ti", obj_rot, w_local) + obj_t
    return wrist_pos, wrist_rot, obj_rot, obj_t


def _wrist_coords(obj, wrist_pos, wrist_rot, obj_rot, obj_t):
    world = np.einsum("tij,nj->tni", obj_rot, obj.points) + obj_t[:, None]
    return np.einsum("tji,tnj->tni", wrist_rot, world - wrist_pos[:, None])


def test_cube_crop_selects_exactly_the_points_inside_the_wrist_cube():
    obj = _object()
    wrist_pos, wrist_rot, obj_rot, obj_t = _poses(12)
    spec = CubeSpec(side=0.06, center=(-0.02, 0.01, 0.0), n_points=500, max_wrist_distance=0.2)
    idx, valid, inside = cube_sensor(obj, wrist_pos, wrist_rot, obj_rot, obj_t, spec, np.random.default_rng(0))
    local = _wrist_coords(obj, wrist_pos, wrist_rot, obj_rot, obj_t)
    truth = np.all(np.abs(local - np.array(spec.center)) <= spec.side / 2, axis=2)   # (T,N)
    np.testing.assert_array_equal(inside, truth.sum(1))
    assert valid.all()
    for f in range(len(idx)):
        chosen = idx[f]
        assert truth[f, chosen].all()
        if truth[f].sum() >= spec.n_points:
            assert len(np.unique(chosen)) == spec.n_points      # a subset without repeats
        else:
            assert set(chosen) == set(np.flatnonzero(truth[f]))  # every inside point, then repeats


def test_cube_is_masked_when_the_wrist_is_far_or_the_crop_is_empty():
    obj = _object()
    wrist_pos, wrist_rot, obj_rot, obj_t = _poses(4)
    far = wrist_pos.copy()
    far[0] += np.array([0.5, 0, 0])            # 0.5 m away: beyond max_wrist_distance
    spec = CubeSpec(side=0.18, center=(0.0, 0.0, 0.0), n_points=100, max_wrist_distance=0.2)
    _, valid, _ = cube_sensor(obj, far, wrist_rot, obj_rot, obj_t, spec, np.random.default_rng(0))
    assert not valid[0] and valid[1:].all()
    # a cube displaced 1 m from the wrist holds no object point
    empty = CubeSpec(side=0.05, center=(1.0, 0.0, 0.0), n_points=100, max_wrist_distance=0.2)
    idx, valid, inside = cube_sensor(obj, wrist_pos, wrist_rot, obj_rot, obj_t, empty, np.random.default_rng(0))
    assert not valid.any() and (inside == 0).all()
    pts = points_in_frame(obj.points, obj.normals, np.where(valid[:, None], idx, -1), obj_rot, obj_t, wrist_rot, wrist_pos)
    assert (pts == 0).all()


def test_sphere_sensor_is_a_random_subset_within_the_radius():
    obj = _object(n=20000)
    rng = np.random.default_rng(3)
    joints = rng.uniform(-0.05, 0.05, size=(5, 21, 3))
    joints[0, 0] = [1.0, 1.0, 1.0]                  # far from the object: empty set
    radius, k = 0.025, 64
    idx, counts = sphere_sensor(obj, joints, radius, k, np.random.default_rng(0))
    d = np.linalg.norm(joints[..., None, :] - obj.points[None, None], axis=-1)    # (T,J,N)
    within = d < radius
    np.testing.assert_array_equal(counts, np.minimum(within.sum(-1), k))
    assert counts[0, 0] == 0 and (idx[0, 0] == -1).all()
    for t in range(5):
        for j in range(21):
            chosen = idx[t, j, : counts[t, j]]
            assert (idx[t, j, counts[t, j]:] == -1).all()
            assert within[t, j, chosen].all() and len(np.unique(chosen)) == len(chosen)
    # not the nearest k: where many points are inside, the chosen ones reach far into the ball
    t, j = np.unravel_index(np.argmax(within.sum(-1)), within.shape[:2])
    assert within[t, j].sum() > 4 * k
    nearest_k = np.sort(d[t, j])[:k]
    assert d[t, j, idx[t, j]].max() > nearest_k.max() * 1.2
    # radius 0 disables the sensor
    idx0, counts0 = sphere_sensor(obj, joints, 0.0, k, np.random.default_rng(0))
    assert (counts0 == 0).all() and (idx0 == -1).all()


def test_points_in_frame_matches_the_direct_transform():
    obj = _object()
    wrist_pos, wrist_rot, obj_rot, obj_t = _poses(3)
    idx = np.random.default_rng(0).integers(0, len(obj), size=(3, 50))
    idx[1, :5] = -1
    got = points_in_frame(obj.points, obj.normals, idx, obj_rot, obj_t, wrist_rot, wrist_pos)
    local = _wrist_coords(obj, wrist_pos, wrist_rot, obj_rot, obj_t)
    for t in range(3):
        ok = idx[t] >= 0
        np.testing.assert_allclose(got[t, ok, :3], local[t, idx[t, ok]], atol=1e-12)
        world_n = obj_rot[t] @ obj.normals[idx[t, ok]].T
        np.testing.assert_allclose(got[t, ok, 3:], (wrist_rot[t].T @ world_n).T, atol=1e-12)
        assert (got[t, ~ok] == 0).all()
    # per-joint frames: leading shape (T,J)
    frames_rot = np.stack([wrist_rot] * 2, 1)
    frames_pos = np.stack([wrist_pos, wrist_pos + 0.01], 1)
    got2 = points_in_frame(obj.points, obj.normals, np.stack([idx, idx], 1), obj_rot, obj_t, frames_rot, frames_pos)
    np.testing.assert_allclose(got2[:, 0], got, atol=1e-12)
    ok = idx >= 0
    shift = np.einsum("tji,j->ti", wrist_rot, np.full(3, 0.01))
    np.testing.assert_allclose(got2[:, 1, :, :3][ok], (got[..., :3] - shift[:, None])[ok], atol=1e-12)


def test_mirrored_object_gives_the_mirrored_crop():
    mesh = trimesh.creation.box(extents=(0.1, 0.04, 0.06))
    pts, face = trimesh.sample.sample_surface(mesh, 3000, seed=0)
    obj = ObjectPoints(pts + np.array([0.03, 0, 0]), mesh.face_normals[face])
    twin = obj.mirrored()
    np.testing.assert_allclose(twin.points, obj.points * [-1, 1, 1])
    q = np.array([[0.05, 0.0, 0.0]])
    i, d = obj.nearest(q)
    i2, d2 = twin.nearest(q * [-1, 1, 1])
    assert i[0] == i2[0] and d[0] == pytest.approx(d2[0])


def test_bad_samples_are_refused():
    with pytest.raises(ValueError, match="NaN"):
        ObjectPoints(np.full((4, 3), np.nan), np.ones((4, 3)))
    with pytest.raises(ValueError, match="N > 0"):
        ObjectPoints(np.zeros((0, 3)), np.zeros((0, 3)))
