"""Bad input to the preprocessing: a clear error naming the file, or the documented mask."""

from __future__ import annotations

import shutil

import numpy as np
import pytest
import trimesh

from pipeline.data.frames import FrameParams
from pipeline.data.frames_build import build_frames
from pipeline.data.records import DataFormatError
from pipeline.data.sensor_cache import CubeParams, build_cube, sample_object
from pipeline.geometry.sensors import CubeSpec, ObjectPoints, cube_sensor


def _copy_tree(src, dst):
    shutil.copytree(src, dst)
    return sorted(dst.glob("grab/s*/*.npz"))


def test_a_corrupt_sequence_stops_the_stage_naming_the_file_unless_skip_bad(tiny_mocap, open_hand_path, tmp_path):
    files = _copy_tree(tiny_mocap, tmp_path / "raw")
    files[0].write_bytes(b"not a zip file")
    with pytest.raises(DataFormatError, match=files[0].name):
        build_frames({str(tmp_path / "raw"): "mocap"}, open_hand_path, tmp_path / "frames", FrameParams(), workers=1)
    assert not (tmp_path / "frames").exists()           # nothing half-written
    table = build_frames({str(tmp_path / "raw"): "mocap"}, open_hand_path, tmp_path / "frames", FrameParams(),
                         workers=1, skip_bad=True)
    assert len(table) > 0 and not table["record"].str.contains(files[0].stem).any()


def test_a_missing_object_mesh_is_named(tiny_mocap, open_hand_path, tmp_path):
    _copy_tree(tiny_mocap, tmp_path / "raw")
    mesh = next((tmp_path / "raw" / "tools" / "object_meshes" / "contact_meshes").glob("box_flat.ply"))
    mesh.unlink()
    with pytest.raises(DataFormatError, match="object mesh not found"):
        build_frames({str(tmp_path / "raw"): "mocap"}, open_hand_path, tmp_path / "frames", FrameParams(), workers=1)
    with pytest.raises(FileNotFoundError, match="empty: no such folder"):
        build_frames({str(tmp_path / "empty"): "mocap"}, open_hand_path, tmp_path / "frames", FrameParams(), workers=1)
    (tmp_path / "empty").mkdir()
    with pytest.raises(FileNotFoundError, match="empty: no sequences under"):
        build_frames({str(tmp_path / "empty"): "mocap"}, open_hand_path, tmp_path / "frames", FrameParams(), workers=1)


def test_the_cube_stage_names_a_missing_frames_cache(tmp_path):
    from pipeline.data.feature_cache import CacheError

    with pytest.raises(CacheError, match="sequences.parquet"):
        build_cube(tmp_path / "frames", tmp_path / "cube", CubeParams(workers=1))


def test_an_open_mesh_is_sampled_and_cropped_like_a_closed_one():
    box = trimesh.creation.box(extents=(0.1, 0.06, 0.04))
    open_box = trimesh.Trimesh(box.vertices, box.faces[2:], process=False)   # one side missing
    assert not open_box.is_watertight
    pts, nrm = sample_object(open_box, "open_box", 3000, 0)
    assert np.isfinite(pts).all() and np.allclose(np.linalg.norm(nrm, axis=1), 1, atol=1e-5)
    obj = ObjectPoints(pts, nrm)
    eye = np.eye(3)[None]
    idx, valid, inside = cube_sensor(obj, np.array([[0.0, 0.0, 0.05]]), eye, eye, np.zeros((1, 3)),
                                     CubeSpec(0.18, (0.0, 0.0, 0.0), 500, 0.2), np.random.default_rng(0))
    assert valid[0] and inside[0] == 3000
    with pytest.raises(ValueError, match="no surface"):
        sample_object(trimesh.Trimesh(np.zeros((3, 3)), np.zeros((0, 3), int)), "empty", 10, 0)


def test_a_failed_write_leaves_the_previous_output_in_place(tmp_path):
    from pipeline.atomic import atomic_dir

    out = tmp_path / "cube"
    with atomic_dir(out) as d:
        (d / "a.parquet").write_text("first")
    with pytest.raises(RuntimeError):
        with atomic_dir(out) as d:
            (d / "a.parquet").write_text("half")
            raise RuntimeError("killed")
    assert (out / "a.parquet").read_text() == "first"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["cube"]


def test_an_intercap_root_without_smplx_stops_the_frames_stage_with_one_line(tmp_path, open_hand_path):
    import os
    import pickle
    import subprocess
    import sys

    import yaml

    from pipeline.data.intercap.smplx_hand import ModelRequiredError

    res = tmp_path / "InterCap" / "Res" / "01" / "03" / "Seg_0" / "res.pkl"
    res.parent.mkdir(parents=True)
    rng = np.random.default_rng(0)
    res.write_bytes(pickle.dumps({k: rng.normal(size=(5, w)) for k, w in
                                  (("betas", 10), ("transl", 3), ("global_orient", 3), ("body_pose", 63),
                                   ("left_hand_pose", 12), ("right_hand_pose", 12), ("ob_pose", 3),
                                   ("ob_trans", 3))}, protocol=2))
    with pytest.raises(ModelRequiredError, match="SMPL-X"):
        build_frames({str(tmp_path / "InterCap"): "mocap"}, open_hand_path, tmp_path / "frames", FrameParams(),
                     workers=1)
    # the stage itself: one line naming the file, exit status 2, no traceback
    root = __import__("pathlib").Path(__file__).resolve().parents[1]
    params = yaml.safe_load((root / "params.yaml").read_text())
    params["hand"]["model_path"] = str(open_hand_path)
    params["data"].update(source="intercap", root=str(tmp_path / "InterCap"))
    params["frames"].update(workers=1, obman_roots=[], real_roots=[])
    work = tmp_path / "work"
    work.mkdir()
    (work / "params.yaml").write_text(yaml.safe_dump(params))
    env = {**os.environ, "PYTHONPATH": str(root)}
    run = subprocess.run([sys.executable, "-m", "stages.frames"], cwd=work, env=env, capture_output=True, text=True)
    assert run.returncode == 2
    last = run.stderr.strip().splitlines()[-1]
    assert last.startswith("stages.frames: error:") and str(res) in last and "SMPL-X" in last
    assert "Traceback" not in run.stderr
