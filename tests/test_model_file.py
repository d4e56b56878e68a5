"""Reading every MANO-format file: the official Python 2 / chumpy pickle, plain pickles, npz."""

from __future__ import annotations

import importlib.util
import pickle
import pickletools
import sys

import numpy as np
import pytest

from pipeline.hand.kinematic_tree import SMPLX_TIP_VERTEX_IDS
from pipeline.hand.model_file import HandModelFileError, read_hand_model, to_mano_dict
from tests.py2_pickle import chumpy_select, dumps_py2, old_csc


def _assert_same_model(a, b):
    for name in ("v_template", "faces", "shapedirs", "posedirs", "j_regressor", "weights",
                 "parents", "joints", "hands_components", "hands_mean", "tip_vertex_ids"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)


def _official_style_dict(data, rng):
    """The open hand laid out like the official MANO_RIGHT.pkl: chumpy shapedirs (a Select
    of 10 of 20 components), old-scipy csc J_regressor, Python 2 strings."""
    d = to_mano_dict(data)
    full = np.concatenate([data.shapedirs, rng.normal(size=data.shapedirs.shape)], axis=-1)
    d["shapedirs"] = chumpy_select(full, keep=data.shapedirs.shape[-1])
    d["J_regressor"] = old_csc(data.j_regressor)
    d["f"] = data.faces.astype(np.uint32)
    del d["tip_vertex_ids"]  # the official file has none
    return d


def test_official_chumpy_pickle_loads_without_chumpy(open_hand, tmp_path):
    assert importlib.util.find_spec("chumpy") is None, "chumpy must not be needed (nor installed)"
    raw = dumps_py2(_official_style_dict(open_hand, np.random.default_rng(0)))
    assert b"chumpy.reordering\nSelect" in raw and b"scipy.sparse.csc\ncsc_matrix" in raw
    assert b"numpy.core.multiarray\n_reconstruct" in raw
    ops = {op.name for op, _, _ in pickletools.genops(raw)}
    assert "SHORT_BINSTRING" in ops and not ops & {"BINUNICODE", "SHORT_BINUNICODE"}  # Python 2 str only
    path = tmp_path / "MANO_RIGHT.pkl"
    path.write_bytes(raw)
    loaded = read_hand_model(path)
    assert "chumpy" not in sys.modules
    np.testing.assert_array_equal(loaded.shapedirs, open_hand.shapedirs)
    np.testing.assert_array_equal(loaded.j_regressor, open_hand.j_regressor)
    np.testing.assert_array_equal(loaded.v_template, open_hand.v_template)
    # no tip ids in the file: the smplx convention is used, and is out of range for this mesh
    # only if the mesh had fewer than 778 vertices
    np.testing.assert_array_equal(loaded.tip_vertex_ids, SMPLX_TIP_VERTEX_IDS)


@pytest.mark.parametrize("protocol", [2, 3, 4, 5])
def test_plain_numpy_pickle_any_protocol(open_hand, tmp_path, protocol):
    path = tmp_path / f"hand_p{protocol}.pkl"
    path.write_bytes(pickle.dumps(to_mano_dict(open_hand), protocol=protocol))
    _assert_same_model(read_hand_model(path), open_hand)


def test_npz_round_trip(open_hand, tmp_path):
    d = to_mano_dict(open_hand)
    d["J_regressor"] = open_hand.j_regressor  # dense in npz, as smplx's converters write
    path = tmp_path / "MANO_RIGHT.npz"
    np.savez(path, **d)
    _assert_same_model(read_hand_model(path), open_hand)


def test_npz_with_sparse_regressor_object(open_hand, tmp_path):
    path = tmp_path / "MANO_RIGHT.npz"
    np.savez(path, **to_mano_dict(open_hand))  # J_regressor becomes a 0-d object array
    _assert_same_model(read_hand_model(path), open_hand)


def _write(tmp_path, d, name="bad.pkl"):
    path = tmp_path / name
    path.write_bytes(pickle.dumps(d, protocol=4))
    return path


def test_missing_tip_ids_on_a_small_mesh_is_a_clear_error(open_hand, tmp_path):
    d = to_mano_dict(open_hand)
    del d["tip_vertex_ids"]
    small = {**d, "v_template": d["v_template"][:700], "shapedirs": d["shapedirs"][:700],
             "posedirs": d["posedirs"][:700], "weights": d["weights"][:700],
             "J_regressor": open_hand.j_regressor[:, :700], "f": d["f"][(d["f"] < 700).all(1)]}
    with pytest.raises(HandModelFileError, match=r"bad\.pkl.*fingertip"):
        read_hand_model(_write(tmp_path, small))


@pytest.mark.parametrize("mutate, message", [
    (lambda d: d.pop("weights"), "missing key.*weights"),
    (lambda d: d.__setitem__("shapedirs", d["shapedirs"][:, :2]), "shapedirs has shape"),
    (lambda d: d.__setitem__("kintree_table", d["kintree_table"][:, ::-1]), "kintree_table"),
    (lambda d: d["v_template"].__setitem__((0, 0), np.nan), "NaN"),
    (lambda d: d.__setitem__("f", d["f"].astype(np.int64) + 10_000), "faces index"),
])
def test_bad_model_files(open_hand, tmp_path, mutate, message):
    d = {k: (v.copy() if isinstance(v, np.ndarray) else v) for k, v in to_mano_dict(open_hand).items()}
    mutate(d)
    with pytest.raises(HandModelFileError, match=rf"bad\.pkl: .*{message}"):
        read_hand_model(_write(tmp_path, d))


def test_unknown_format_and_missing_file(tmp_path):
    with pytest.raises(HandModelFileError, match="not found"):
        read_hand_model(tmp_path / "nope.pkl")
    other = tmp_path / "hand.obj"
    other.write_text("v 0 0 0\n")
    with pytest.raises(HandModelFileError, match="unknown hand model format"):
        read_hand_model(other)
