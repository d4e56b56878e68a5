"""Scaled copies of the training objects (params.yaml object_variants)."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
import trimesh

from pipeline.data.object_variants import ObjectVariantsParams, axis_factors, scaled_variants, variant_name
from pipeline.data.objects import ObjectMesh, write_library
from pipeline.params import ParamsError, dataclass_params


def _objects():
    box = trimesh.creation.box(extents=(0.10, 0.04, 0.02))
    box.apply_translation((0.3, -0.2, 0.1))  # off the origin: copies scale about the box's centre
    ball = trimesh.creation.icosphere(subdivisions=2, radius=0.03)
    return [ObjectMesh("brick", "user", box), ObjectMesh("mug", "user", ball),  # mug is a test object
            ObjectMesh("apple", "user", ball.copy())]  # apple is a val object


def test_copies_stretch_each_axis_by_its_factor_and_skip_held_out_objects():
    objs = _objects()
    params = ObjectVariantsParams(per_train_object=3, scale=(0.5, 2.0), seed=4)
    copies = scaled_variants(objs, params)
    assert [c.name for c in copies] == ["brick-v1", "brick-v2", "brick-v3"]
    for k, copy in enumerate(copies, start=1):
        factors = axis_factors("brick", k, (0.5, 2.0), 4)
        assert ((factors >= 0.5) & (factors <= 2.0)).all()
        np.testing.assert_allclose(copy.mesh.extents, np.array([0.10, 0.04, 0.02]) * factors, rtol=1e-12)
        np.testing.assert_allclose(copy.mesh.bounds.mean(0), objs[0].mesh.bounds.mean(0), atol=1e-12)
        np.testing.assert_allclose(copy.mesh.volume, objs[0].mesh.volume * factors.prod(), rtol=1e-9)
        np.testing.assert_array_equal(copy.mesh.faces, objs[0].mesh.faces)
    assert len({tuple(axis_factors("brick", k, (0.5, 2.0), 4)) for k in (1, 2, 3)}) == 3
    # the original is untouched
    np.testing.assert_allclose(objs[0].mesh.extents, (0.10, 0.04, 0.02), rtol=1e-12)


def test_copies_are_seeded_and_independent_of_the_other_objects():
    objs = _objects()
    params = ObjectVariantsParams(per_train_object=2, seed=1)
    alone = scaled_variants(objs[:1], params)
    together = scaled_variants(objs[::-1], params)
    for a, b in zip(alone, together):
        np.testing.assert_array_equal(a.mesh.vertices, b.mesh.vertices)
    other_seed = scaled_variants(objs[:1], ObjectVariantsParams(per_train_object=2, seed=2))
    assert not np.allclose(alone[0].mesh.vertices, other_seed[0].mesh.vertices)
    assert scaled_variants(objs, ObjectVariantsParams()) == []


def test_copies_join_the_library_as_training_objects(tmp_path):
    objs = _objects()
    copies = scaled_variants(objs, ObjectVariantsParams(per_train_object=1))
    index = write_library(objs + copies, tmp_path, sample_points=500, seed=0)
    assert dict(zip(index["name"], index["split"])) == {"brick": "train", "mug": "test", "apple": "val",
                                                         variant_name("brick", 1): "train"}
    samples = pd.read_parquet(tmp_path / "samples.parquet")
    assert (samples["object"] == "brick-v1").sum() == 500


@pytest.mark.parametrize("cfg, problem", [({"per_train_object": -1}, "per_train_object must be >= 0"),
                                          ({"scale": [1.2, 0.8]}, "0 < low <= high"),
                                          ({"scale": [0.0, 1.0]}, "0 < low <= high"),
                                          ({"copies": 2}, "unknown key")])
def test_bad_settings_are_refused(cfg, problem):
    with pytest.raises(ParamsError, match=problem):
        dataclass_params(ObjectVariantsParams, cfg, "object_variants")
