"""GRAB reader: conventions against GRAB's own recipe, and broken files."""

from __future__ import annotations

import os

import numpy as np
import pytest
import trimesh
from scipy.spatial.transform import Rotation

from pipeline.data.grab import (grab_hand_entry, grab_object_entry, hand_part_id, iter_grab,
                                read_grab_sequence, write_npz_deterministic)
from pipeline.data.records import DataFormatError
from pipeline.safe_pickle import UnsafePickleError


def _make_grab_tree(root, open_hand, t=5, seed=0, name="mug_pass_1", subject="s1"):
    rng = np.random.default_rng(seed)
    (root / "tools/subject_meshes/male").mkdir(parents=True, exist_ok=True)
    (root / "tools/object_meshes/contact_meshes").mkdir(parents=True, exist_ok=True)
    trimesh.Trimesh(open_hand.v_template, open_hand.faces, process=False).export(
        root / f"tools/subject_meshes/male/{subject}_rhand.ply")
    trimesh.Trimesh(open_hand.v_template * [-1, 1, 1], open_hand.faces[:, ::-1], process=False).export(
        root / f"tools/subject_meshes/male/{subject}_lhand.ply")
    box = trimesh.creation.box(extents=(0.08, 0.06, 0.1))
    box.export(root / "tools/object_meshes/contact_meshes/mug.ply")
    rot = Rotation.random(t, random_state=seed).as_matrix()
    obj_t = rng.normal(size=(t, 3))
    hands = {k: grab_hand_entry(rng.normal(size=(t, 3)), 0.3 * rng.normal(size=(t, 45)), rng.normal(size=(t, 3)),
                                open_hand.hands_components, f"tools/subject_meshes/male/{subject}_{k}.ply")
             for k in ("rhand", "lhand")}
    contact = np.zeros((t, len(box.vertices)), np.int8)
    contact[2, :3] = hand_part_id("right", 4)
    arrays = {"gender": "male", "sbj_id": subject, "obj_name": "mug", "motion_intent": "pass",
              "framerate": np.float64(120), "n_frames": np.int64(t), "n_comps": np.int64(24),
              "rhand": hands["rhand"], "lhand": hands["lhand"],
              "object": grab_object_entry(rot, obj_t, "tools/object_meshes/contact_meshes/mug.ply", "object_mesh"),
              "contact": {"object": contact}}
    path = root / "grab" / subject / f"{name}.npz"
    path.parent.mkdir(parents=True, exist_ok=True)
    write_npz_deterministic(path, arrays)
    return path, rot, obj_t, box, hands


def test_reader_matches_grab_recipe(tmp_path, open_hand):
    path, rot, obj_t, box, hands = _make_grab_tree(tmp_path, open_hand)
    rec = read_grab_sequence(path, "right")
    # GRAB's own recipe, independently: np.load(allow_pickle) + .item(); verts = v @ R + t
    raw = np.load(path, allow_pickle=True)
    obj = raw["object"].item()
    go = obj["params"]["global_orient"]
    grab_verts = np.einsum("vi,tij->tvj", box.vertices, Rotation.from_rotvec(go).as_matrix()) + obj["params"]["transl"][:, None]
    ours = np.einsum("tij,vj->tvi", rec.object_rotation, box.vertices) + rec.object_translation[:, None]
    np.testing.assert_allclose(ours, grab_verts, atol=1e-6)
    np.testing.assert_allclose(ours, np.einsum("tij,vj->tvi", rot, box.vertices) + obj_t[:, None], atol=1e-5)
    rh = raw["rhand"].item()["params"]
    np.testing.assert_array_equal(rec.hand_pose, rh["fullpose"])
    np.testing.assert_array_equal(rec.global_orient, rh["global_orient"])
    assert rec.fps == 120 and rec.num_frames == 5 and rec.object_name == "mug" and rec.subject == "s1"
    np.testing.assert_allclose(rec.hand_template, open_hand.v_template, atol=1e-6)
    assert rec.contact[2, 0] == 44 and rec.contact.sum() == 3 * 44  # right middle1 = SMPL-X joint 43, + 1
    left = read_grab_sequence(path, "left")
    np.testing.assert_array_equal(left.hand_pose, raw["lhand"].item()["params"]["fullpose"])
    assert left.side == "left"


def test_a_tree_of_links_into_a_cache_reads_from_the_tree(tmp_path, open_hand):
    """DVC's symlink cache type leaves every file a link into the cache: the mesh paths are taken
    from the tree the link lies in, not from the cache folder the link points to."""
    path, *_ = _make_grab_tree(tmp_path / "real", open_hand)
    cache = tmp_path / "cache"
    cache.mkdir()
    (cache / "blob").write_bytes(path.read_bytes())
    path.unlink()
    os.symlink(cache / "blob", path)
    rec = read_grab_sequence(path, "right")
    np.testing.assert_allclose(rec.hand_template, open_hand.v_template, atol=1e-6)
    assert rec.object_mesh == tmp_path / "real/tools/object_meshes/contact_meshes/mug.ply"


def test_writer_is_deterministic(tmp_path, open_hand):
    a, *_ = _make_grab_tree(tmp_path / "a", open_hand)
    b, *_ = _make_grab_tree(tmp_path / "b", open_hand)
    assert a.read_bytes() == b.read_bytes()


def test_part_ids():
    assert hand_part_id("right", 0) == 22 and hand_part_id("right", 15) == 55
    assert hand_part_id("left", 0) == 21 and hand_part_id("left", 1) == 26 and hand_part_id("left", 15) == 40


def _rewrite(path, mutate):
    data = {k: (v.item() if v.ndim == 0 and v.dtype == object else v) for k, v in np.load(path, allow_pickle=True).items()}
    mutate(data)
    write_npz_deterministic(path, data)


@pytest.mark.parametrize("mutate, message", [
    (lambda d: d.pop("object"), "missing key 'object'"),
    (lambda d: d["rhand"]["params"].pop("fullpose"), "missing key 'params.fullpose'"),
    (lambda d: d["rhand"]["params"].__setitem__("fullpose", np.zeros((5, 44))), "fullpose' has shape"),
    (lambda d: d["object"]["params"]["transl"].__setitem__((1, 1), np.nan), "NaN"),
    (lambda d: d["object"].__setitem__("object_mesh", "tools/nowhere.ply"), "object mesh not found"),
])
def test_broken_files(tmp_path, open_hand, mutate, message):
    path, *_ = _make_grab_tree(tmp_path, open_hand)
    _rewrite(path, mutate)
    with pytest.raises(DataFormatError, match=rf"mug_pass_1.npz: .*{message}"):
        read_grab_sequence(path, "right")


def test_malicious_file_refused_and_iter_skip(tmp_path, open_hand):
    good, *_ = _make_grab_tree(tmp_path, open_hand, name="apple_lift_1")
    bad, *_ = _make_grab_tree(tmp_path, open_hand, name="mug_pass_1")
    marker = tmp_path / "pwned"

    class Evil:
        def __reduce__(self):
            return os.system, (f"touch {marker}",)

    arr = np.empty((), dtype=object)
    arr[()] = Evil()
    np.savez(bad, rhand=arr)
    with pytest.raises(UnsafePickleError, match="mug_pass_1.npz"):
        list(iter_grab(tmp_path, sides=("right",)))
    records = list(iter_grab(tmp_path, sides=("right",), skip_bad=True))
    assert [r.name for r in records] == ["s1/apple_lift_1"]
    assert not marker.exists()
    with pytest.raises(FileNotFoundError, match="no GRAB sequences"):
        list(iter_grab(tmp_path / "empty"))
