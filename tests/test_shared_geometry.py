"""The shared math of pipeline/geometry (Kabsch, the object frame, mirroring, closest points)
and the one mesh loader: known answers, and bit-identity with the formulas each caller used
before they were merged (copied here as they were), so the stages' outputs stay byte-identical."""

from __future__ import annotations

import numpy as np
import pytest
import torch
import trimesh

import pipeline.geometry.sensors as sensors
import pipeline.geometry.trajectory_feature as trajectory_feature
from pipeline.data.mesh_file import read_mesh
from pipeline.data.objects import surface_sample
from pipeline.data.records import DataFormatError
from pipeline.errors import UserError
from pipeline.geometry.kabsch import kabsch_rotation, rigid_motion
from pipeline.geometry.mirror import MIRROR, mirrored_mesh
from pipeline.geometry.object_field import ObjectField
from pipeline.geometry.object_frame import to_object_frame, wrist_to_world
from pipeline.geometry.rotations import axis_angle_to_matrix
from pipeline.geometry.sensors import CubeSpec, ObjectPoints, cube_sensor, sphere_sensor


# --- the formulas as they were before the merge ----------------------------------------------

def _old_obman_kabsch(source, target):  # pipeline/data/obman.py kabsch
    source = np.asarray(source, dtype=np.float64)
    target = np.asarray(target, dtype=np.float64)
    cs, ct = source.mean(0), target.mean(0)
    h = (source - cs).T @ (target - ct)
    u, _, vt = np.linalg.svd(h)
    d = np.sign(np.linalg.det(vt.T @ u.T)) or 1.0
    rotation = vt.T @ np.diag([1.0, 1.0, d]) @ u.T
    return rotation, ct - rotation @ cs


def _old_fit_mano_kabsch_rotation(source, target):  # model/fit_mano.py kabsch_rotation
    source = source.expand_as(target)
    cov = target.transpose(-1, -2) @ source
    u, _, vh = torch.linalg.svd(cov)
    d = torch.sign(torch.linalg.det(u @ vh))
    fix = torch.diag_embed(torch.stack([torch.ones_like(d), torch.ones_like(d), d], -1))
    return u @ fix @ vh


def _old_matmul_object_frame(points, rotations, translations):  # evaluation/metrics.py, synth/sequences.py
    return (points - translations[:, None]) @ rotations


def _old_torch_object_frame(points, rotations, translations):  # model/fit_mano.py _object_frame
    return torch.einsum("tpi,tij->tpj", points - translations[:, None], rotations)


def _old_einsum_object_frame(x, object_rot, object_transl):  # geometry/sensors.py to_object_frame
    shape = x.shape
    flat = x.reshape(shape[0], -1, 3)
    return np.einsum("tji,tpj->tpi", object_rot, flat - object_transl[:, None]).reshape(shape)


def _poses(rng, t):
    return axis_angle_to_matrix(rng.normal(size=(t, 3))), rng.normal(size=(t, 3)) * 0.1


# --- Kabsch ----------------------------------------------------------------------------------

def test_rigid_motion_is_bit_identical_to_the_old_obman_kabsch():
    rng = np.random.default_rng(0)
    for n in (3, 4, 21, 100):
        for _ in range(20):
            src, dst = rng.normal(size=(n, 3)), rng.normal(size=(n, 3))
            old_r, old_t = _old_obman_kabsch(src, dst)
            new_r, new_t = rigid_motion(src, dst)
            assert np.array_equal(new_r, old_r) and np.array_equal(new_t, old_t)
        mirrored = rng.normal(size=(n, 3))
        assert all(np.array_equal(a, b) for a, b in zip(rigid_motion(mirrored, mirrored * MIRROR),
                                                        _old_obman_kabsch(mirrored, mirrored * MIRROR)))


@pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
def test_torch_kabsch_is_bit_identical_to_the_old_fit_mano_one(dtype):
    g = torch.Generator().manual_seed(0)
    for shared_source in (True, False):
        source = torch.randn(4, 3, generator=g, dtype=dtype)
        if not shared_source:
            source = torch.randn(50, 4, 3, generator=g, dtype=dtype)
        target = torch.randn(50, 4, 3, generator=g, dtype=dtype)
        assert torch.equal(kabsch_rotation(source, target), _old_fit_mano_kabsch_rotation(source, target))


def test_kabsch_recovers_a_rotation_and_never_reflects():
    rng = np.random.default_rng(1)
    src = rng.normal(size=(10, 3))
    rot, _ = rigid_motion(src, src * MIRROR)
    assert np.linalg.det(rot) == pytest.approx(1.0)
    r_true = axis_angle_to_matrix(np.array([0.3, -2.0, 1.0]))
    rot, t = rigid_motion(src, src @ r_true.T + [1.0, 2.0, 3.0])
    np.testing.assert_allclose(rot, r_true, atol=1e-12)
    np.testing.assert_allclose(t, [1.0, 2.0, 3.0], atol=1e-12)
    g = torch.Generator().manual_seed(2)
    source = torch.randn(6, 3, generator=g, dtype=torch.float64)
    rots = axis_angle_to_matrix(torch.randn(4, 3, generator=g, dtype=torch.float64))
    target = (rots @ source.T).transpose(-1, -2)
    assert torch.allclose(kabsch_rotation(source, target), rots, atol=1e-10)
    assert torch.allclose(torch.linalg.det(kabsch_rotation(source, source[None] * torch.tensor([-1.0, 1.0, 1.0],
                                                                                           dtype=torch.float64))),
                          torch.ones(1, dtype=torch.float64))


# --- the object frame ------------------------------------------------------------------------

def test_to_object_frame_inverts_the_object_pose():
    rng = np.random.default_rng(1)
    rot, t = _poses(rng, 3)
    local = rng.normal(size=(3, 5, 3))
    world = np.einsum("tij,tnj->tni", rot, local) + t[:, None]
    np.testing.assert_allclose(to_object_frame(world, rot, t), local, atol=1e-12)
    np.testing.assert_allclose(to_object_frame(world[:, 0], rot, t), local[:, 0], atol=1e-12)   # (T,3)


def test_wrist_to_world_on_a_known_pose_and_inverting_the_wrist_coordinates():
    # a quarter turn about z, the wrist at (1, 2, 3): the wrist's x axis points along world y
    rot = np.array([[[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]]])
    pos = np.array([[1.0, 2.0, 3.0]])
    local = np.array([[[1.0, 0.0, 0.0], [0.0, 0.0, 0.5]]])
    np.testing.assert_allclose(wrist_to_world(local, pos, rot), [[[1.0, 3.0, 3.0], [1.0, 2.0, 3.5]]], atol=1e-15)
    # the inverse of the wrist coordinates R^T (x - w) the sensors use, on random poses
    rng = np.random.default_rng(3)
    rots, w = _poses(rng, 4)
    x = rng.normal(size=(4, 21, 3))
    back = wrist_to_world(np.einsum("tji,tkj->tki", rots, x - w[:, None]), w, rots)
    np.testing.assert_allclose(back, x, atol=1e-12)


def test_to_object_frame_is_bit_identical_to_the_old_matmul_and_torch_forms():
    rng = np.random.default_rng(2)
    rot, t = _poses(rng, 40)
    pts = rng.normal(size=(40, 778, 3)) * 0.1
    assert np.array_equal(to_object_frame(pts, rot, t), _old_matmul_object_frame(pts, rot, t))
    for dtype in (torch.float32, torch.float64):
        p = torch.as_tensor(pts, dtype=dtype).requires_grad_(True)
        r = torch.as_tensor(rot, dtype=dtype).requires_grad_(True)
        tt = torch.as_tensor(t, dtype=dtype)
        grad = torch.as_tensor(rng.normal(size=pts.shape), dtype=dtype)
        new, old = to_object_frame(p, r, tt), _old_torch_object_frame(p, r, tt)
        assert torch.equal(new, old)
        for a, b in zip(torch.autograd.grad(new, (p, r), grad), torch.autograd.grad(old, (p, r), grad)):
            assert torch.equal(a, b)


def _sample(mesh, n=4000):
    pts, nrm = surface_sample(mesh, n, 0)
    return ObjectPoints(pts, nrm)


def test_the_sensors_and_nearest_points_are_unchanged_by_the_merged_object_frame(monkeypatch):
    """The sensors and the trajectory feature used an einsum form, which differs from the
    matmul form in the last bit: their outputs (indices, float32 closest points) must not."""
    rng = np.random.default_rng(3)
    mesh = trimesh.creation.icosphere(3, 0.06)
    mesh.vertices = mesh.vertices * [1.0, 0.7, 1.4]
    obj, field = _sample(mesh), ObjectField(mesh)
    t = 400
    rot, transl = _poses(rng, t)
    wrist_rot = axis_angle_to_matrix(rng.normal(size=(t, 3)))
    wrist = np.einsum("tij,tj->ti", rot, rng.normal(size=(t, 3)) * 0.08) + transl
    joints = rng.normal(size=(t, 21, 3)) * 0.07
    spec = CubeSpec(side=0.12, center=(0.01, -0.02, 0.0), n_points=200, max_wrist_distance=0.2)

    def run(object_frame):  # the sphere's queries come from the object frame (sensor_cache.sphere_indices)
        cube = cube_sensor(obj, wrist, wrist_rot, rot, transl, spec, np.random.default_rng(7))
        sphere = sphere_sensor(obj, object_frame(joints, rot, transl), 0.03, 50, np.random.default_rng(8))
        near = trajectory_feature.nearest_object_points(field, wrist, rot, transl, mirrored=True)
        return (*cube, *sphere, *near)

    new = run(to_object_frame)
    monkeypatch.setattr(sensors, "to_object_frame", _old_einsum_object_frame)
    monkeypatch.setattr(trajectory_feature, "to_object_frame", _old_einsum_object_frame)
    old = run(_old_einsum_object_frame)
    assert new[1].any() and (new[4] > 0).any()
    assert not np.array_equal(to_object_frame(joints, rot, transl), _old_einsum_object_frame(joints, rot, transl))
    for a, b in zip(new[:-1], old[:-1]):   # sensor indices, validity, counts; the nearest points (world)
        assert np.array_equal(a, b)
    # the wrist's distance differs in the last bit; the frames stage only compares it with
    # max_wrist_distance (it is not stored)
    np.testing.assert_allclose(new[-1], old[-1], rtol=1e-14, atol=0)


# --- closest points (the former SurfaceQuery) --------------------------------------------------

def _old_surface_query_closest(mesh, points, mirrored):  # pipeline/data/frames.py SurfaceQuery.closest
    import open3d as o3d
    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(o3d.core.Tensor(np.asarray(mesh.vertices, np.float32)),
                        o3d.core.Tensor(np.asarray(mesh.faces, np.uint32)))
    q = points * MIRROR if mirrored else points
    c = scene.compute_closest_points(o3d.core.Tensor(np.asarray(q, np.float32)))["points"].numpy().astype(np.float64)
    c = c * MIRROR if mirrored else c
    return c, np.linalg.norm(c - points, axis=1)


@pytest.mark.parametrize("mesh", [trimesh.creation.icosphere(3, 0.05), trimesh.creation.box((0.1, 0.2, 0.05)),
                                  trimesh.creation.cylinder(0.03, 0.1, sections=37)])
def test_closest_points_are_bit_identical_to_the_old_surface_query(mesh):
    rng = np.random.default_rng(4)
    mesh = trimesh.Trimesh(mesh.vertices + rng.normal(size=mesh.vertices.shape) * 1e-3 + 0.0123456789, mesh.faces,
                           process=False)
    field = ObjectField(mesh)
    points = rng.normal(size=(5000, 3)) * 0.1
    for mirrored in (False, True):
        new = (field.mirrored() if mirrored else field).closest_points(points)
        old = _old_surface_query_closest(mesh, points, mirrored)
        assert np.array_equal(new[0], old[0]) and np.array_equal(new[1], old[1])


def test_closest_points_of_a_box():
    field = ObjectField(trimesh.creation.box((0.2, 0.2, 0.2)))
    closest, dist = field.closest_points(np.array([[0.5, 0.0, 0.0], [0.0, 0.05, 0.0]]))
    np.testing.assert_allclose(closest, [[0.1, 0.0, 0.0], [0.0, 0.1, 0.0]], atol=1e-7)
    np.testing.assert_allclose(dist, [0.4, 0.05], atol=1e-7)
    closest, _ = field.mirrored().closest_points(np.array([[0.5, 0.0, 0.0]]))
    np.testing.assert_allclose(closest, [[0.1, 0.0, 0.0]], atol=1e-7)


# --- mirroring -------------------------------------------------------------------------------

def test_mirrored_mesh_keeps_vertex_order_and_outward_normals():
    mesh = trimesh.creation.box((0.1, 0.2, 0.3))
    mesh.apply_translation([0.05, 0.0, 0.0])
    mirrored = mirrored_mesh(mesh)
    np.testing.assert_array_equal(mirrored.vertices, mesh.vertices * [-1.0, 1.0, 1.0])
    np.testing.assert_array_equal(mirrored.faces, mesh.faces[:, ::-1])
    assert mirrored.volume == pytest.approx(mesh.volume) and mirrored.volume > 0
    assert mirrored.bounds[1][0] == pytest.approx(0.0) and mirrored.bounds[0][0] == pytest.approx(-0.1)


# --- the mesh loader -------------------------------------------------------------------------

def test_read_mesh_keeps_the_stored_vertices_and_refuses_bad_files(tmp_path):
    mesh = trimesh.creation.icosphere(2, 0.05)
    path = tmp_path / "ball.ply"
    path.write_bytes(trimesh.exchange.ply.export_ply(mesh, encoding="binary"))
    loaded = read_mesh(path)
    np.testing.assert_array_equal(loaded.vertices, mesh.vertices.astype(np.float32))   # ply stores float32
    np.testing.assert_array_equal(loaded.faces, mesh.faces)
    (tmp_path / "junk.ply").write_bytes(b"not a mesh")
    (tmp_path / "points.ply").write_bytes(trimesh.exchange.ply.export_ply(
        trimesh.PointCloud(mesh.vertices), encoding="ascii"))
    nan = mesh.copy()
    nan.vertices[0] = np.nan
    (tmp_path / "nan.ply").write_bytes(trimesh.exchange.ply.export_ply(nan, encoding="binary"))
    for name, message in (("ball.xyz", "unknown mesh format"), ("missing.ply", "not found"),
                          ("junk.ply", "cannot read mesh|no triangles"), ("points.ply", "no triangles"),
                          ("nan.ply", "NaN or infinite")):
        with pytest.raises(DataFormatError, match=message) as err:
            read_mesh(tmp_path / name)
        assert isinstance(err.value, UserError) and str(tmp_path / name) in str(err.value)
