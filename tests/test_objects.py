"""The object library: sources, preparation, files."""

from __future__ import annotations

import hashlib

import numpy as np
import pandas as pd
import pytest
import trimesh

from pipeline.data.objects import (folder_objects, grab_objects, myosuite_object_dir, primitive_objects,
                                   read_index, read_object_mesh, write_library)
from pipeline.data.splits import TEST_OBJECTS, VAL_OBJECTS, object_name_from_stem, object_split


def test_primitive_library_files(tmp_path):
    objs = primitive_objects()[:4]
    index = write_library(objs, tmp_path, sample_points=2000, seed=0)
    assert list(index["name"]) == [o.name for o in objs]
    assert index["watertight"].all() and (index["split"] == "train").all()
    samples = pd.read_parquet(tmp_path / "samples.parquet")
    for name in index["name"]:
        mesh = read_object_mesh(tmp_path, name)
        np.testing.assert_allclose(mesh.bounds.mean(0), 0.0, atol=1e-9)  # centred
        s = samples[samples["object"] == name]
        assert len(s) == 2000
        pts = s[["x", "y", "z"]].to_numpy()
        _, dist, _ = trimesh.proximity.closest_point(mesh, pts)
        assert dist.max() < 1e-5  # on the surface
        np.testing.assert_allclose(np.linalg.norm(s[["nx", "ny", "nz"]].to_numpy(), axis=1), 1.0, atol=1e-5)
    # seeded: the same params give the same bytes
    again = tmp_path / "again"
    write_library(objs, again, sample_points=2000, seed=0)
    for f in ("index.parquet", "samples.parquet", "meshes/box_small.ply"):
        assert (again / f).read_bytes() == (tmp_path / f).read_bytes()


def test_user_mesh_folder(tmp_path):
    folder = tmp_path / "mine"
    folder.mkdir()
    trimesh.creation.box(extents=(0.1, 0.05, 0.02)).export(folder / "brick.stl")
    trimesh.creation.icosphere(radius=0.03).export(folder / "ball.obj")
    trimesh.creation.cylinder(radius=0.02, height=0.1).export(folder / "rod.ply")
    (folder / "notes.txt").write_text("not a mesh")
    names = [o.name for o in folder_objects(folder)]
    assert names == ["ball", "brick", "rod"]
    with pytest.raises(FileNotFoundError, match="no .ply/.obj/.stl"):
        folder_objects(_empty(tmp_path))
    (folder / "bad.ply").write_text("ply\nformat ascii 1.0\nelement vertex 3\nend_header\n1 2\n")
    with pytest.raises(ValueError, match="bad.ply"):
        folder_objects(folder)


def _empty(tmp_path):
    d = tmp_path / "empty"
    d.mkdir()
    return d


@pytest.mark.skipif(myosuite_object_dir() is None, reason="myosuite (GRAB's meshes) not installed")
def test_grab_objects_from_myosuite():
    objs = grab_objects()
    names = [o.name for o in objs]
    assert len(names) == 50 and len(set(names)) == 50
    assert set(TEST_OBJECTS) <= set(names) and set(VAL_OBJECTS) <= set(names)
    assert not {"coffeemug", "rubberduck", "wristwatch", "cubemiddle", "human", "table"} & set(names)
    digests = {hashlib.md5(o.mesh.vertices.tobytes()).hexdigest() for o in objs}
    assert len(digests) == 50  # no duplicate meshes left
    mug = next(o for o in objs if o.name == "mug").mesh
    assert 0.05 < mug.extents.max() < 0.2  # metres


def test_split_and_names():
    assert object_split("mug") == "test" and object_split("apple") == "val" and object_split("hammer") == "train"
    assert object_name_from_stem("mug_drink_2") == "mug"


def test_missing_library_is_clear(tmp_path):
    with pytest.raises(FileNotFoundError, match="index.parquet"):
        read_index(tmp_path)
