"""InterCap res.pkl: parsing both layouts, validation, object names, the SMPL-X requirement,
and (with a fake SMPL-X model, since the real one is licensed) the wrist conversion."""

from __future__ import annotations

import dataclasses
import os
import pickle

import numpy as np
import pytest
import torch

from pipeline.data.intercap.layout import (INTERCAP_OBJECTS, intercap_object_mesh, intercap_object_name,
                                           intercap_path_ids)
from pipeline.data.intercap.res_arrays import load_intercap_arrays
from pipeline.data.intercap.sequence import read_intercap_sequence
from pipeline.data.intercap.smplx_hand import ModelRequiredError, chain_rotation, pca_to_flat_pose
from pipeline.data.records import DataFormatError
from pipeline.geometry.rotations import axis_angle_to_matrix
from pipeline.hand.layer import HandModel
from pipeline.safe_pickle import UnsafePickleError

T = 5


def _stacks(seed=0, n_frames=T):
    rng = np.random.default_rng(seed)
    return {
        "betas": rng.normal(size=(n_frames, 10)),
        "transl": rng.normal(size=(n_frames, 3)),
        "global_orient": rng.normal(size=(n_frames, 3)),
        "body_pose": 0.3 * rng.normal(size=(n_frames, 63)),
        "left_hand_pose": rng.normal(size=(n_frames, 12)),
        "right_hand_pose": rng.normal(size=(n_frames, 12)),
        "ob_pose": rng.normal(size=(n_frames, 3)),
        "ob_trans": rng.normal(size=(n_frames, 3)),
    }


def _res_path(root, sub=3, obj=5, seg=2):
    path = root / "InterCap" / "Res" / f"{sub:02d}" / f"{obj:02d}" / f"Seg_{seg}" / "res.pkl"
    path.parent.mkdir(parents=True, exist_ok=True)
    return path


def _dump(path, data):
    path.write_bytes(pickle.dumps(data, protocol=2))
    return path


def test_stacked_and_per_frame_layouts_parse_alike(tmp_path):
    data = _stacks()
    stacked = _dump(_res_path(tmp_path, seg=0), data)
    # a third-party layout: per-frame dicts, (1,k) rows, body_pose (21,3), float32
    frames = [{k: (v[t].reshape(21, 3) if k == "body_pose" else v[t][None]).astype(np.float32)
               for k, v in data.items()} for t in range(T)]
    listed = _dump(_res_path(tmp_path, seg=1), frames)
    a, b = load_intercap_arrays(stacked), load_intercap_arrays(listed)
    assert set(a) == set(b) == set(data)
    for key, value in data.items():
        assert a[key].shape == value.shape and a[key].dtype == np.float64
        np.testing.assert_array_equal(a[key], value)
        np.testing.assert_allclose(b[key], value, rtol=1e-6, atol=1e-6)


def test_tolerated_shapes(tmp_path):
    data = _stacks()
    variant = {**data, "betas": data["betas"][0], "global_orient": data["global_orient"][:, None],
               "ob_pose": data["ob_pose"][:, None], "body_pose": data["body_pose"].reshape(T, 21, 3)}
    out = load_intercap_arrays(_dump(_res_path(tmp_path), variant))
    np.testing.assert_array_equal(out["betas"], np.repeat(data["betas"][:1], T, axis=0))
    np.testing.assert_array_equal(out["global_orient"], data["global_orient"])
    np.testing.assert_array_equal(out["body_pose"], data["body_pose"])


@pytest.mark.parametrize("change, pattern", [
    (lambda d: d.pop("ob_trans"), r"missing key\(s\) ob_trans"),
    (lambda d: d.__setitem__("transl", d["transl"][:, :2]), r"transl has shape \(5, 2\), expected \(T, 3\)"),
    (lambda d: d.__setitem__("ob_pose", d["ob_pose"][:-1]), "ob_pose has 4 frames, transl has 5"),
    (lambda d: d["right_hand_pose"].__setitem__((2, 3), np.nan), "right_hand_pose contains NaN"),
    (lambda d: d.__setitem__("left_hand_pose", d["left_hand_pose"][:, :6]), "PCA coefficients"),
    (lambda d: d.__setitem__("betas", d["betas"][:3]), "betas has shape"),
])
def test_bad_stacks_name_the_file(tmp_path, change, pattern):
    data = _stacks()
    change(data)
    path = _dump(_res_path(tmp_path), data)
    with pytest.raises(DataFormatError, match=pattern) as info:
        load_intercap_arrays(path)
    assert str(path) in str(info.value) and "\n" not in str(info.value)


def test_bad_frame_lists_name_the_file(tmp_path):
    data = _stacks()
    frames = [{k: v[t] for k, v in data.items()} for t in range(T)]
    del frames[3]["transl"]
    path = _dump(_res_path(tmp_path), frames)
    with pytest.raises(DataFormatError, match="transl is missing from frame 3") as info:
        load_intercap_arrays(path)
    assert str(path) in str(info.value)
    _dump(path, [])
    with pytest.raises(DataFormatError, match="empty"):
        load_intercap_arrays(path)
    _dump(path, "not frames")
    with pytest.raises(DataFormatError, match="got str"):
        load_intercap_arrays(path)


class _Exploit:
    def __init__(self, marker):
        self.marker = marker

    def __reduce__(self):
        return os.system, (f"touch {self.marker}",)


def test_malicious_res_pkl_runs_nothing(tmp_path):
    marker = tmp_path / "pwned"
    path = _dump(_res_path(tmp_path), {"transl": _Exploit(marker)})
    with pytest.raises(UnsafePickleError, match="refused") as info:
        load_intercap_arrays(path)
    assert str(path) in str(info.value) and not marker.exists()


def test_object_names_from_paths(tmp_path):
    assert len(INTERCAP_OBJECTS) == 10
    expected = ["suitcase", "skateboard", "soccerball", "umbrella", "racket", "toolbox", "chair",
                "bottle", "cup", "stool"]
    for obj_id, name in enumerate(expected, start=1):
        path = tmp_path / "Res" / "07" / f"{obj_id:02d}" / "Seg_0" / "res.pkl"
        assert intercap_object_name(path) == name
        assert intercap_object_name(obj_id) == name
        assert intercap_object_mesh(path) == tmp_path / "objs" / f"{obj_id:02d}.ply"
    assert intercap_path_ids(tmp_path / "Res" / "7" / "9" / "Seg_3" / "res.pkl") == ("07", "09", "Seg_3")
    with pytest.raises(DataFormatError, match="1..10"):
        intercap_object_name(tmp_path / "Res" / "01" / "11" / "Seg_0" / "res.pkl")
    with pytest.raises(DataFormatError, match="Res/<subject>"):
        intercap_object_name(tmp_path / "somewhere" / "res.pkl")


def test_smplx_model_is_required(tmp_path, open_hand_path):
    path = _dump(_res_path(tmp_path), _stacks())
    with pytest.raises(ModelRequiredError, match="needs the SMPL-X model.*smplx_model_dir=") as info:
        read_intercap_sequence(path, hand_model_path=open_hand_path)
    assert str(path) in str(info.value) and isinstance(info.value, ValueError)
    with pytest.raises(ModelRequiredError, match="not found; pass smplx_model_dir="):
        read_intercap_sequence(path, tmp_path / "no_such_dir", hand_model_path=open_hand_path)
    empty = tmp_path / "models"
    empty.mkdir()
    with pytest.raises(ModelRequiredError, match="SMPLX_FEMALE.npz"):  # subject 03 is female
        read_intercap_sequence(path, empty, hand_model_path=open_hand_path)
    with pytest.raises(ModelRequiredError, match="hand_model_path="):
        read_intercap_sequence(path, empty)


def test_pca_and_chain_helpers():
    rng = np.random.default_rng(0)
    comps, mean, coeffs = rng.normal(size=(45, 45)), rng.normal(size=45), rng.normal(size=(3, 12))
    np.testing.assert_allclose(pca_to_flat_pose(coeffs, comps, mean), coeffs @ comps[:12] + mean)
    local = axis_angle_to_matrix(rng.normal(size=(2, 4, 3)))
    parents = np.array([-1, 0, 1, 0])
    np.testing.assert_allclose(chain_rotation(local, parents, 2), local[:, 0] @ local[:, 1] @ local[:, 2])
    np.testing.assert_allclose(chain_rotation(local, parents, 3), local[:, 0] @ local[:, 3])


# --- a fake SMPL-X model (the real one is licensed): right topology, made-up geometry ------

_BODY_PARENTS = [-1, 0, 0, 0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 9, 9, 12, 13, 14, 16, 17, 18, 19, 15, 15, 15]


def _hand_parents(wrist, start):
    return [wrist if k % 3 == 0 else start + k - 1 for k in range(15)]


SMPLX_PARENTS = _BODY_PARENTS + _hand_parents(20, 25) + _hand_parents(21, 40)
N_VERTS = 10475
RIGHT_WRIST_VERTS = np.arange(100, 108)  # skinned to the right wrist only


def _fake_smplx(path):
    rng = np.random.default_rng(5)
    joints = np.cumsum(0.05 * rng.normal(size=(55, 3)), axis=0)
    v = rng.normal(scale=0.3, size=(N_VERTS, 3))
    v[:55] = joints
    v[RIGHT_WRIST_VERTS] = joints[21] + 0.03 * rng.normal(size=(len(RIGHT_WRIST_VERTS), 3))
    regressor = np.zeros((55, N_VERTS))
    regressor[np.arange(55), np.arange(55)] = 1.0
    weights = np.zeros((N_VERTS, 55))
    weights[np.arange(N_VERTS), rng.integers(0, 55, N_VERTS)] = 1.0
    weights[np.arange(55)] = np.eye(55)
    weights[RIGHT_WRIST_VERTS] = 0.0
    weights[RIGHT_WRIST_VERTS, 21] = 1.0
    shapedirs = 0.01 * rng.normal(size=(N_VERTS, 3, 20))
    shapedirs[:200] = 0.0  # joints and wrist-bound vertices do not change with shape
    comps = [np.linalg.qr(rng.normal(size=(45, 45)))[0] for _ in range(2)]
    np.savez(path, v_template=v, f=rng.integers(0, N_VERTS, size=(2000, 3)), shapedirs=shapedirs,
             posedirs=np.zeros((N_VERTS, 3, 486), dtype=np.float32), J_regressor=regressor,
             kintree_table=np.array([SMPLX_PARENTS, list(range(55))]), weights=weights,
             hands_componentsl=comps[0], hands_componentsr=comps[1],
             hands_meanl=0.1 * rng.normal(size=45), hands_meanr=0.1 * rng.normal(size=45),
             lmk_faces_idx=np.arange(51), lmk_bary_coords=np.full((51, 3), 1.0 / 3.0))
    return path


def test_wrist_from_fake_smplx(tmp_path, open_hand):
    smplx = pytest.importorskip("smplx")
    model_dir = tmp_path / "smplx_models"
    model_dir.mkdir()
    model_file = _fake_smplx(model_dir / "SMPLX_NEUTRAL.npz")
    data = _stacks(seed=3)
    path = _dump(_res_path(tmp_path), data)
    # a template whose wrist is off the origin, so transl must subtract the wrist joint j0
    shifted = dataclasses.replace(open_hand, v_template=open_hand.v_template + [0.09, 0.01, -0.02],
                                  joints=open_hand.joints + [0.09, 0.01, -0.02])
    hand = HandModel(shifted, dtype=torch.float64)
    record = read_intercap_sequence(path, model_dir, "right", hand_model=hand, gender="neutral", batch_size=2)

    assert record.num_frames == T and record.object_name == "racket" and record.subject == "03"
    assert record.object_mesh == tmp_path / "InterCap" / "objs" / "05.ply"
    fake = np.load(model_file)
    np.testing.assert_allclose(record.hand_pose,
                               data["right_hand_pose"] @ fake["hands_componentsr"][:12] + fake["hands_meanr"],
                               atol=1e-12)
    np.testing.assert_allclose(record.object_rotation, axis_angle_to_matrix(data["ob_pose"]), atol=1e-12)
    np.testing.assert_array_equal(record.object_translation, data["ob_trans"])
    # independent reference: smplx itself, on the vertices rigidly bound to the right wrist
    ref = smplx.SMPLX(str(model_file), ext="npz", use_pca=True, num_pca_comps=12, flat_hand_mean=False,
                      batch_size=T, dtype=torch.float64)
    t = {k: torch.as_tensor(v) for k, v in data.items()}
    with torch.no_grad():
        out = ref(betas=t["betas"], global_orient=t["global_orient"], body_pose=t["body_pose"],
                  left_hand_pose=t["left_hand_pose"], right_hand_pose=t["right_hand_pose"], transl=t["transl"])
    posed = out.vertices.numpy()[:, RIGHT_WRIST_VERTS]
    rest = (fake["v_template"][RIGHT_WRIST_VERTS] - fake["v_template"][21]).astype(np.float32)
    rot = axis_angle_to_matrix(record.global_orient)
    expected = np.einsum("tij,vj->tvi", rot, rest) + record.joints[:, None, 0]
    np.testing.assert_allclose(expected, posed, atol=1e-5)
    np.testing.assert_allclose(record.joints[:, 1:16], out.joints.numpy()[:, 40:55], atol=1e-9)
    # transl puts the hand model's wrist on the SMPL-X wrist
    with torch.no_grad():
        mano = hand(torch.as_tensor(record.global_orient), torch.as_tensor(record.hand_pose),
                    transl=torch.as_tensor(record.transl))
    np.testing.assert_allclose(mano.joints[:, 0].numpy(), record.joints[:, 0], atol=1e-9)
