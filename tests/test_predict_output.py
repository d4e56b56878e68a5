"""`gears predict --out DIR` writes its own files only: hands.npz and meshes/hand_*.ply."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest
import trimesh

from model.clips import PREDICTION, clip_from_prediction
from model.predict_io import OutputDirError, write_prediction
from model.trajectory import Trajectory
from pipeline.errors import UserError
from pipeline.geometry.rotations import axis_angle_to_matrix

OBJECT = trimesh.creation.icosphere(subdivisions=1, radius=0.03)


def _trajectory(frames: int) -> Trajectory:
    t = np.arange(frames, dtype=np.float64)
    return Trajectory(np.zeros((frames, 3)), np.zeros((frames, 3)), np.stack([0.01 * t, 0 * t, 0 * t], 1),
                      axis_angle_to_matrix(np.stack([0 * t, 0.1 * t, 0 * t], 1)), 30.0)


def _write(pred, out, meshes: bool = True):
    return write_prediction(pred, out, _trajectory(len(pred.vertices)), OBJECT, "ball", meshes=meshes)


def _prediction(frames: int, offset: float = 0.0) -> SimpleNamespace:
    box = trimesh.creation.box((0.02, 0.03, 0.04))
    verts = np.stack([np.asarray(box.vertices) + offset + 0.01 * t for t in range(frames)])
    t3 = np.zeros((frames, 3))
    return SimpleNamespace(vertices=verts, faces=np.asarray(box.faces), joints=np.zeros((frames, 21, 3)),
                           global_orient=t3, hand_pose=np.zeros((frames, 45)), betas=np.zeros(10), transl=t3,
                           network_joints=np.zeros((frames, 21, 3)), init_joints=np.zeros((frames, 21, 3)), fps=30.0)


def test_the_users_files_in_the_output_folder_stay(tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    (out / "notes.txt").write_text("mine")
    (out / "sub").mkdir()
    (out / "sub" / "keep.npz").write_bytes(b"x")
    _write(_prediction(4), out)
    assert (out / "notes.txt").read_text() == "mine" and (out / "sub" / "keep.npz").read_bytes() == b"x"
    assert sorted(p.name for p in (out / "meshes").iterdir()) == [f"hand_{t:05d}.ply" for t in range(4)]
    with np.load(out / "hands.npz") as data:
        assert data["vertices"].shape == (4, 8, 3)


def test_a_shorter_prediction_replaces_all_the_earlier_meshes(tmp_path):
    out = tmp_path / "out"
    _write(_prediction(5), out)
    _write(_prediction(2, offset=1.0), out)
    names = sorted(p.name for p in (out / "meshes").iterdir())
    assert names == ["hand_00000.ply", "hand_00001.ply"]
    mesh = trimesh.load(out / "meshes" / "hand_00001.ply", process=False)
    np.testing.assert_allclose(mesh.vertices, _prediction(2, offset=1.0).vertices[1], atol=1e-6)
    _write(_prediction(3), out, meshes=False)   # --no-meshes: the old meshes no longer match
    assert not (out / "meshes").exists() and (out / "hands.npz").is_file()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]        # no temporaries left


def test_a_meshes_folder_holding_foreign_files_is_refused_untouched(tmp_path):
    out = tmp_path / "out"
    (out / "meshes").mkdir(parents=True)
    (out / "meshes" / "object.ply").write_text("mine")
    with pytest.raises(OutputDirError, match="did not write.*object.ply") as err:
        _write(_prediction(2), out)
    assert isinstance(err.value, UserError)
    assert sorted(p.name for p in out.rglob("*")) == ["meshes", "object.ply"]


def test_the_output_holds_the_object_and_its_trajectory_and_plays_back_as_a_clip(tmp_path):
    pred = _prediction(4)
    _write(pred, tmp_path / "out")
    clip = clip_from_prediction(tmp_path / "out")
    traj = _trajectory(4)
    assert clip.name == "ball" and clip.fps == 30.0 and clip.num_frames == 4 and list(clip.hands) == [PREDICTION]
    assert clip.truth is None
    np.testing.assert_allclose(clip.hands[PREDICTION], pred.vertices, atol=1e-6)
    np.testing.assert_array_equal(clip.object_faces, OBJECT.faces)
    np.testing.assert_allclose(clip.object_vertices, OBJECT.vertices, atol=1e-6)
    np.testing.assert_allclose(clip.object_rot, traj.object_rot, atol=1e-6)
    # frame 3: the object turned by 0.3 rad about y and moved 3 cm along x
    np.testing.assert_allclose(clip.object_at(3), OBJECT.vertices @ axis_angle_to_matrix(np.array([0, 0.3, 0])).T
                               + [0.03, 0, 0], atol=1e-6)


def test_a_folder_that_is_no_prediction_output_is_refused_in_one_line(tmp_path):
    with pytest.raises(UserError, match="hands.npz: not found"):
        clip_from_prediction(tmp_path)
    np.savez(tmp_path / "hands.npz", vertices=np.zeros((2, 3, 3)))
    with pytest.raises(UserError, match="older gears predict"):
        clip_from_prediction(tmp_path)
