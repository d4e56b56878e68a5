"""Synthetic GRAB-format MoCap, checked by an independent reading of the files:
GRAB's loading recipe, smplx.MANO with the subject template, GRAB's object formula."""

from __future__ import annotations

import hashlib

import numpy as np
import pandas as pd
import pytest

from pipeline.data.grab import iter_grab
from pipeline.data.objects import primitive_objects, write_library
from pipeline.data.synth.mocap import MocapParams, synthesize_mocap
from pipeline.hand.mirror import mirror_hand_model
from pipeline.hand.model_file import write_hand_model
from tests.grab_check import check_sequence

OBJECTS = ("cylinder_can", "box_flat")


@pytest.fixture(scope="module")
def dataset(tmp_path_factory, open_hand_path, open_hand):
    root = tmp_path_factory.mktemp("mocap")
    lib = root / "objects"
    write_library([o for o in primitive_objects() if o.name in OBJECTS], lib, 4096, 0)
    params = MocapParams(sequences_per_train_object=2, left_fraction=0.5, workers=1, subjects=3)
    rows = synthesize_mocap(lib, open_hand_path, root / "raw", params)
    models = root / "models"
    write_hand_model(open_hand, models / "MANO_RIGHT.pkl")
    write_hand_model(mirror_hand_model(open_hand), models / "MANO_LEFT.pkl")
    return root, rows, params, lib


def test_files_in_grab_layout(dataset):
    root, rows, _, _ = dataset
    raw = root / "raw"
    assert rows["written"].all(), rows
    assert len(rows) == 4 and set(rows["side"]) == {"left", "right"}
    for rel in rows["path"]:
        assert (raw / rel).is_file()
    assert sorted(p.name for p in (raw / "tools/object_meshes/contact_meshes").iterdir()) == \
        sorted([f"{n}.ply" for n in OBJECTS] + ["table.ply"])
    assert len(list((raw / "tools/subject_meshes").glob("*/*_rhand.ply"))) == 3


def test_independent_reading_finds_contact_during_grasp_only(dataset):
    root, rows, _, _ = dataset
    for rel, side in zip(rows["path"], rows["side"]):
        r = check_sequence(root / "raw", root / "raw" / rel, root / "models")
        assert r["side"] == side and not r["other_hand_contact"]
        grasp, closest = r["contact_frames"], r["closest"]
        assert len(grasp) > 0, rel
        assert (closest[grasp] <= 0.003).all(), (rel, closest[grasp].max())     # touching while grasped
        assert (closest[grasp] >= -0.003).all(), (rel, closest[grasp].min())    # penetration <= 3 mm
        first = grasp[0]
        assert (closest[: first // 2] > 0.003).all(), rel                         # not touching before
        assert (closest[:first] > -0.0005).all(), rel                              # never inside before
        t = r["object_transl"]
        np.testing.assert_allclose(t[:first], np.broadcast_to(t[0], t[:first].shape), atol=1e-6)  # still until grasped


def test_reader_round_trip(dataset):
    root, rows, _, _ = dataset
    records = {(r.name, r.side): r for r in iter_grab(root / "raw")}
    for rel, side in zip(rows["path"], rows["side"]):
        name = rel[len("grab/"):-len(".npz")]
        rec = records[(name, side)]
        data = np.load(root / "raw" / rel, allow_pickle=True)
        hand = data["rhand" if side == "right" else "lhand"].item()["params"]
        np.testing.assert_array_equal(rec.hand_pose, hand["fullpose"])
        np.testing.assert_array_equal(rec.transl, hand["transl"])
        assert rec.synthetic and rec.fps == 120.0 and rec.contact.shape[0] == rec.num_frames


def test_same_params_same_bytes_for_any_worker_count(dataset, tmp_path, open_hand_path):
    root, rows, params, lib = dataset
    again = synthesize_mocap(lib, open_hand_path, tmp_path / "raw", MocapParams(**{**params.__dict__, "workers": 2}))
    pd.testing.assert_frame_equal(again, rows)   # the manifest too (no timings in it)
    for rel in list(rows["path"]) + ["tools/subject_meshes/male/s1_rhand.ply"]:
        a = hashlib.md5((root / "raw" / rel).read_bytes()).hexdigest()
        b = hashlib.md5((tmp_path / "raw" / rel).read_bytes()).hexdigest()
        assert a == b, rel


def test_a_sequence_does_not_change_when_others_are_added(dataset, tmp_path, open_hand_path):
    """Each object's takes are seeded by its name: dropping an object and adding a take
    leaves the earlier takes of the other object byte for byte as they were."""
    root, rows, params, lib = dataset
    more = MocapParams(**{**params.__dict__, "sequences_per_train_object": 3, "objects": ["box_flat"]})
    again = synthesize_mocap(lib, open_hand_path, tmp_path / "raw", more)
    before = sorted(p for p in rows["path"] if "box_flat" in p)
    after = sorted(again["path"])
    assert len(before) == 2 and len(after) == 3 and set(before) < set(after)
    for rel in before:
        assert (root / "raw" / rel).read_bytes() == (tmp_path / "raw" / rel).read_bytes(), rel


def test_gears_data_show_and_synth(dataset, tmp_path, open_hand_path):
    from matplotlib.image import imread

    from gears.cli import main

    root, *_ = dataset
    out = tmp_path / "sheet.png"
    assert main(["data", "show", "--out", str(out), "--grasps", str(tmp_path / "none"),
                 "--mocap", str(root / "raw"), "--hand", str(open_hand_path), "--count", "3"]) == 0
    sheets = sorted(tmp_path.glob("sheet*.png"))
    assert sheets and imread(sheets[0]).shape[1] >= 3 * 300
    meshes = tmp_path / "meshes"
    meshes.mkdir()
    next(o for o in primitive_objects() if o.name == "cylinder_can").mesh.export(meshes / "can.stl")
    synth_out = tmp_path / "mine"
    assert main(["data", "synth", "--objects", str(meshes), "--out", str(synth_out), "--sequences", "1",
                 "--hand", str(open_hand_path), "--workers", "1"]) == 0
    files = list((synth_out / "grab").glob("s*/can_*.npz"))
    assert len(files) == 1 and (synth_out / "tools/object_meshes/contact_meshes/can.ply").is_file()


def test_grasp_type_odds_draw_each_type_at_its_share_and_equal_odds_draw_as_before():
    from pipeline.data.synth.grasps import GRASP_TYPES, GraspSettings, draw_grasp_type
    a, b = np.random.default_rng(7), np.random.default_rng(7)
    assert [draw_grasp_type(a, (2.0,) * 4) for _ in range(200)] == [GRASP_TYPES[b.integers(4)] for _ in range(200)]
    rng = np.random.default_rng(0)
    drawn = [draw_grasp_type(rng, (0.0, 1.0, 0.0, 3.0)) for _ in range(20_000)]
    share = {t: drawn.count(t) / len(drawn) for t in GRASP_TYPES}
    assert share["power"] == share["tripod"] == 0.0
    assert abs(share["lateral"] - 0.75) < 0.015          # binomial sd 0.003: five of them
    for bad in ((1.0, 1.0), (0.0, 0.0, 0.0, 0.0), (1.0, -1.0, 1.0, 1.0), (1.0, float("nan"), 1.0, 1.0)):
        with pytest.raises(ValueError, match="type_weights"):
            GraspSettings(type_weights=bad)
