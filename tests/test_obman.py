"""ObMan meta files: write -> read round trip, the global-pose fit, and bad files."""

from __future__ import annotations

import logging
import os
import pickle

import numpy as np
import pytest
import torch
import trimesh

from pipeline.data.obman.camera import look_at_camera
from pipeline.data.obman.hand_fit import fit_global_pose
from pipeline.data.obman.meta_format import (OBMAN_FROM_OURS, OURS_FROM_OBMAN, obman_to_ours_joints,
                                             ours_to_obman_joints)
from pipeline.data.obman.meta_reader import iter_obman, read_obman_meta
from pipeline.data.obman.meta_writer import write_obman_meta
from pipeline.data.records import DataFormatError, StaticGrasp
from pipeline.geometry.rotations import axis_angle_to_matrix
from pipeline.hand.kinematic_tree import JOINT_NAMES
from pipeline.hand.layer import HandModel
from pipeline.safe_pickle import UnsafePickleError, load_pickle

FLIP = np.diag([1.0, -1.0, -1.0])


@pytest.fixture(scope="module")
def models(open_hand):
    return {side: HandModel(open_hand, side=side, dtype=torch.float64) for side in ("right", "left")}


@pytest.fixture()
def box_mesh(tmp_path):
    path = tmp_path / "objects" / "box.ply"
    path.parent.mkdir()
    trimesh.creation.box(extents=(0.08, 0.05, 0.12)).export(path)
    return path


def _pose(model, go, hp, betas, transl):
    t = [torch.as_tensor(np.asarray(x, dtype=np.float64)[None]) for x in (go, hp, betas, transl)]
    with torch.no_grad():
        out = model(*t)
    return out.vertices[0].numpy(), out.joints[0].numpy()


def _grasp(model, mesh, seed):
    rng = np.random.default_rng(seed)
    go, hp = rng.normal(size=3), 0.3 * rng.normal(size=45)
    betas, transl = 0.5 * rng.normal(size=10), rng.uniform(-0.08, 0.08, size=3)
    verts, joints = _pose(model, go, hp, betas, transl)
    return StaticGrasp(object_name="box", object_mesh=mesh, side=model.side, global_orient=go,
                       hand_pose=hp, betas=betas, transl=transl, vertices=verts, joints=joints,
                       grasp_type="power", seed=seed)


def _meta_path(root, split="train", idx=0):
    return root / "obman" / split / "meta" / f"{idx:08d}.pkl"


def _write(path, grasp, scale=1.0, seed=0, **kwargs):
    return write_obman_meta(path, grasp, scale, np.random.default_rng(seed), path.parent.parent.name, **kwargs)


def _rewrite(path, **changes):
    meta = load_pickle(path)
    meta.update(changes)
    for key, value in changes.items():
        if value is None:
            del meta[key]
    path.write_bytes(pickle.dumps(meta, protocol=2))


def test_joint_reordering_is_the_design_bijection():
    assert sorted(OBMAN_FROM_OURS) == list(range(21))
    expected = ["wrist"] + [f"{finger}{k}" for finger in ("thumb", "index", "middle", "ring", "pinky")
                            for k in ("1", "2", "3", "_tip")]
    assert [JOINT_NAMES[i] for i in OBMAN_FROM_OURS] == expected
    x = np.random.default_rng(0).normal(size=(4, 21, 3))
    np.testing.assert_array_equal(obman_to_ours_joints(ours_to_obman_joints(x)), x)
    np.testing.assert_array_equal(ours_to_obman_joints(obman_to_ours_joints(x)), x)
    assert [OBMAN_FROM_OURS[i] for i in OURS_FROM_OBMAN] == list(range(21))


@pytest.mark.parametrize("side", ["right", "left"])
def test_fit_global_pose_recovers_known_pose(models, side):
    model = models[side]
    rng = np.random.default_rng(7)
    for _ in range(5):
        go, hp = rng.normal(size=3) * 1.5, 0.4 * rng.normal(size=45)
        betas, transl = rng.normal(size=10), rng.normal(size=3)
        _, joints = _pose(model, go, hp, betas, transl)
        go_fit, transl_fit = fit_global_pose(model, hp, betas, joints)
        np.testing.assert_allclose(axis_angle_to_matrix(go_fit), axis_angle_to_matrix(go), atol=1e-9)
        np.testing.assert_allclose(transl_fit, transl, atol=1e-9)


def test_camera_looks_at_the_object_from_0p4_to_0p6_m():
    rng = np.random.default_rng(3)
    for _ in range(20):
        extr = look_at_camera(rng)
        rot, t = extr[:3, :3], extr[:3, 3]
        np.testing.assert_allclose(rot @ rot.T, np.eye(3), atol=1e-12)
        assert np.linalg.det(rot) == pytest.approx(1.0)
        # the object centre (world origin) lies on the Blender camera's -z axis
        assert abs(t[0]) < 1e-12 and abs(t[1]) < 1e-12 and 0.4 <= -t[2] <= 0.6


@pytest.mark.parametrize("side, scale", [("right", 1.0), ("left", 0.15)])
def test_round_trip(models, tmp_path, box_mesh, side, scale):
    model = models[side]
    comps = model.hands_components.numpy()  # the side's own components (a left model's are mirrored)
    grasp = _grasp(model, box_mesh, seed=11)
    path = _write(_meta_path(tmp_path), grasp, scale=scale, hand_components=comps)
    meta = load_pickle(path)
    record, obj_scale = read_obman_meta(path, hand_model=model)

    assert obj_scale == pytest.approx(scale, rel=1e-12)
    assert record.num_frames == 1 and record.side == side and record.source == "obman"
    assert record.object_mesh.resolve() == box_mesh.resolve() and record.synthetic
    extr = meta["cam_extr"]
    to_cv = FLIP @ extr[:3, :3], FLIP @ extr[:3, 3]
    joints_cv = grasp.joints @ to_cv[0].T + to_cv[1]
    verts_cv = grasp.vertices @ to_cv[0].T + to_cv[1]
    np.testing.assert_allclose(record.joints[0], joints_cv, atol=1e-9)
    # re-posed through the model with the recovered parameters
    verts, joints = _pose(model, record.global_orient[0], record.hand_pose[0], record.betas, record.transl[0])
    assert np.abs(joints - joints_cv).max() < 1e-6
    assert np.abs(verts - verts_cv).max() < 1e-6

    # the object pose (with the scale) maps the mesh where the writer's camera puts it
    mesh_v = trimesh.load(box_mesh, process=False).vertices
    rot, trans = record.object_rotation[0], record.object_translation[0]
    np.testing.assert_allclose(rot @ rot.T, np.eye(3), atol=1e-12)
    obj_cv = (obj_scale * mesh_v) @ rot.T + trans
    np.testing.assert_allclose(obj_cv, (scale * mesh_v) @ to_cv[0].T + to_cv[1], atol=1e-12)
    hom = np.c_[mesh_v, np.ones(len(mesh_v))]
    np.testing.assert_allclose(obj_cv, (hom @ meta["affine_transform"].T)[:, :3] @ FLIP.T, atol=1e-12)
    # hand-object geometry is what the grasp had in the object frame
    d_grasp = np.linalg.norm(grasp.joints[:, None] - scale * mesh_v[None], axis=-1)
    d_record = np.linalg.norm(record.joints[0][:, None] - obj_cv[None], axis=-1)
    np.testing.assert_allclose(d_record, d_grasp, atol=1e-9)

    # documented file conventions: Blender frame, ObMan joint order, camera-frame global pose
    joints_blender = grasp.joints @ extr[:3, :3].T + extr[:3, 3]
    np.testing.assert_allclose(meta["coords_3d"], ours_to_obman_joints(joints_blender), atol=1e-12)
    v_file, _ = _pose(model, meta["hand_pose"][:3], meta["hand_pose"][3:], meta["shape"], meta["hand_trans"])
    assert np.abs(v_file - meta["verts_3d"]).max() < 1e-9
    np.testing.assert_allclose(meta["pca_pose"] @ comps, grasp.hand_pose, atol=1e-10)
    assert not os.path.isabs(meta["obj_path"])
    # the PCA articulation reads back the same hand
    record_pca, _ = read_obman_meta(path, hand_model=model, articulation="pca_pose")
    np.testing.assert_allclose(record_pca.hand_pose, record.hand_pose, atol=1e-9)
    np.testing.assert_allclose(record_pca.transl, record.transl, atol=1e-9)


def test_object_path_is_taken_in_the_tree_of_links(models, tmp_path, box_mesh):
    """A mesh that links into a cache folder (DVC's symlink cache type) is recorded by its place
    in the tree, so the reader finds it beside the dataset, not relative to the cache."""
    cache = tmp_path / "cache"
    cache.mkdir()
    (cache / "blob").write_bytes(box_mesh.read_bytes())
    linked = tmp_path / "objects" / "linked.ply"
    os.symlink(cache / "blob", linked)
    path = _write(_meta_path(tmp_path), _grasp(models["right"], linked, seed=3))
    assert load_pickle(path)["obj_path"] == os.path.join("..", "objects", "linked.ply")
    record, _ = read_obman_meta(path, hand_model=models["right"])
    assert record.object_mesh == tmp_path / "obman" / ".." / "objects" / "linked.ply"


def test_real_obman_45d_hand_pose_reads_alike(models, tmp_path, box_mesh):
    path = _write(_meta_path(tmp_path), _grasp(models["right"], box_mesh, seed=8))
    full, _ = read_obman_meta(path, hand_model=models["right"])
    meta = load_pickle(path)
    _rewrite(path, hand_pose=meta["hand_pose"][3:], hand_trans=None, hand_global_rot=None, cam_extr=None,
             cam_calib=None, synthetic=None)  # real files hold only the articulation, no camera
    short, _ = read_obman_meta(path, hand_model=models["right"])
    np.testing.assert_allclose(short.global_orient, full.global_orient, atol=1e-12)
    np.testing.assert_allclose(short.transl, full.transl, atol=1e-12)
    assert not short.synthetic


def test_reader_loads_the_model_for_each_side(open_hand_path, models, tmp_path, box_mesh):
    path = _write(_meta_path(tmp_path), _grasp(models["left"], box_mesh, seed=2))
    record, _ = read_obman_meta(path, hand_model_path=open_hand_path)
    assert record.side == "left"
    with pytest.raises(ValueError, match="hand_model_path"):
        read_obman_meta(path, hand_model=models["right"])


def test_shapenet_layout(models, tmp_path, box_mesh):
    path = _write(_meta_path(tmp_path), _grasp(models["right"], box_mesh, seed=3))
    real_obj_path = "/sequoia/data2/dataset/shapenet/ShapeNetCore.v2/02876657/abc/models/model_normalized.pkl"
    _rewrite(path, obj_path=real_obj_path, class_id="02876657", sample_id="abc")
    shapenet = tmp_path / "ShapeNetCore.v2"
    mesh = shapenet / "02876657" / "abc" / "models" / "model_normalized.obj"
    mesh.parent.mkdir(parents=True)
    trimesh.creation.box().export(mesh)
    record, _ = read_obman_meta(path, shapenet_root=shapenet, hand_model=models["right"])
    assert record.object_mesh == mesh and record.object_name == "02876657-abc"
    with pytest.raises(DataFormatError, match="shapenet_root"):
        read_obman_meta(path, hand_model=models["right"])


def _broken(kind, path):
    meta = load_pickle(path)
    if kind == "missing key":
        _rewrite(path, coords_3d=None)
        return r"missing key\(s\) coords_3d"
    if kind == "wrong shape":
        _rewrite(path, verts_3d=meta["verts_3d"][:, :2])
        return r"verts_3d has shape \(\d+, 2\), expected"
    if kind == "other hand model":
        _rewrite(path, verts_3d=meta["verts_3d"][:778])
        return "verts_3d has 778 vertices but the hand model has"
    if kind == "NaN":
        joints = meta["coords_3d"].copy()
        joints[4, 1] = np.nan
        _rewrite(path, coords_3d=joints)
        return "coords_3d contains NaN"
    if kind == "bad side":
        _rewrite(path, side="both")
        return "side must be 'right' or 'left', got 'both'"
    if kind == "mesh not found":
        _rewrite(path, obj_path="objects/missing.ply")
        return r"object mesh .*missing\.ply not found"
    if kind == "not a scaled rotation":
        affine = meta["affine_transform"].copy()
        affine[:3, 0] *= 2.0
        _rewrite(path, affine_transform=affine)
        return "not a uniformly scaled rotation"
    if kind == "wrong articulation":
        pose = meta["hand_pose"].copy()
        pose[3:] += 0.5
        _rewrite(path, hand_pose=pose)
        return r"misses the stored hand by .* mm"
    if kind == "corrupt":
        path.write_bytes(path.read_bytes()[:100])
        return "not a readable pickle"
    raise AssertionError(kind)


@pytest.mark.parametrize("kind", ["missing key", "wrong shape", "other hand model", "NaN", "bad side", "mesh not found",
                                  "not a scaled rotation", "wrong articulation", "corrupt"])
def test_broken_files_give_one_line_errors(models, tmp_path, box_mesh, kind):
    path = _write(_meta_path(tmp_path), _grasp(models["right"], box_mesh, seed=4))
    read_obman_meta(path, hand_model=models["right"])  # sound before breaking it
    pattern = _broken(kind, path)
    with pytest.raises(DataFormatError, match=pattern) as info:
        read_obman_meta(path, hand_model=models["right"])
    message = str(info.value)
    assert str(path) in message and "\n" not in message


class _Exploit:
    def __init__(self, marker):
        self.marker = marker

    def __reduce__(self):
        return os.system, (f"touch {self.marker}",)


def test_malicious_pickle_is_refused_and_runs_nothing(models, tmp_path):
    marker = tmp_path / "pwned"
    path = _meta_path(tmp_path)
    path.parent.mkdir(parents=True)
    path.write_bytes(pickle.dumps({"side": "right", "payload": _Exploit(marker)}, protocol=2))
    with pytest.raises(UnsafePickleError, match="os.system|posix.system") as info:
        read_obman_meta(path, hand_model=models["right"])
    assert str(path) in str(info.value)
    assert not marker.exists()


def test_iter_obman_stops_or_skips_bad_files(models, tmp_path, box_mesh, caplog):
    root = tmp_path / "obman"
    for idx in range(3):
        _write(_meta_path(tmp_path, "val", idx), _grasp(models["right"], box_mesh, seed=20 + idx), seed=idx)
    bad = _meta_path(tmp_path, "val", 1)
    _rewrite(bad, side="up")

    seen = []
    with pytest.raises(DataFormatError, match="00000001.pkl"):
        for record, _ in iter_obman(root, "val", hand_model=models["right"]):
            seen.append(record.name)
    assert seen == ["obman_val_00000000"]

    with caplog.at_level(logging.WARNING, logger="pipeline.data.obman"):
        names = [r.name for r, _ in iter_obman(root, "val", hand_model=models["right"], skip_bad=True)]
    assert names == ["obman_val_00000000", "obman_val_00000002"]
    warnings = [r.getMessage() for r in caplog.records if r.levelno == logging.WARNING]
    assert len(warnings) == 1 and str(bad) in warnings[0] and "\n" not in warnings[0]


def test_writer_checks_layout_and_grasp(models, tmp_path, box_mesh):
    grasp = _grasp(models["right"], box_mesh, seed=5)
    with pytest.raises(ValueError, match="meta"):
        write_obman_meta(tmp_path / "x.pkl", grasp, 1.0, np.random.default_rng(0), "train")
    bad = StaticGrasp(**{**grasp.__dict__, "joints": grasp.joints[:20]})
    with pytest.raises(ValueError, match="joints has shape"):
        _write(_meta_path(tmp_path), bad)
    assert not _meta_path(tmp_path).exists()
