"""`gears predict --out DIR` writes its own files only: hands.npz and meshes/hand_*.ply."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest
import trimesh

from model.predict_io import OutputDirError, write_prediction
from pipeline.errors import UserError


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
    write_prediction(_prediction(4), out)
    assert (out / "notes.txt").read_text() == "mine" and (out / "sub" / "keep.npz").read_bytes() == b"x"
    assert sorted(p.name for p in (out / "meshes").iterdir()) == [f"hand_{t:05d}.ply" for t in range(4)]
    with np.load(out / "hands.npz") as data:
        assert data["vertices"].shape == (4, 8, 3)


def test_a_shorter_prediction_replaces_all_the_earlier_meshes(tmp_path):
    out = tmp_path / "out"
    write_prediction(_prediction(5), out)
    write_prediction(_prediction(2, offset=1.0), out)
    names = sorted(p.name for p in (out / "meshes").iterdir())
    assert names == ["hand_00000.ply", "hand_00001.ply"]
    mesh = trimesh.load(out / "meshes" / "hand_00001.ply", process=False)
    np.testing.assert_allclose(mesh.vertices, _prediction(2, offset=1.0).vertices[1], atol=1e-6)
    write_prediction(_prediction(3), out, meshes=False)   # --no-meshes: the old meshes no longer match
    assert not (out / "meshes").exists() and (out / "hands.npz").is_file()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]        # no temporaries left


def test_a_meshes_folder_holding_foreign_files_is_refused_untouched(tmp_path):
    out = tmp_path / "out"
    (out / "meshes").mkdir(parents=True)
    (out / "meshes" / "object.ply").write_text("mine")
    with pytest.raises(OutputDirError, match="did not write.*object.ply") as err:
        write_prediction(_prediction(2), out)
    assert isinstance(err.value, UserError)
    assert sorted(p.name for p in out.rglob("*")) == ["meshes", "object.ply"]
