"""The restricted unpickler: admits MANO/dataset data classes, refuses everything else."""

from __future__ import annotations

import io
import os
import pickle
import subprocess
import zipfile

import numpy as np
import pytest
import scipy.sparse

from pipeline.safe_pickle import UnsafePickleError, load_npz, load_pickle


class _Evil:
    def __init__(self, func, args):
        self.func, self.args = func, args

    def __reduce__(self):
        return self.func, self.args


def _marker_payloads(marker):
    cmd = f"touch {marker}"
    return {
        "os.system": _Evil(os.system, (cmd,)),
        "builtins.eval": _Evil(eval, (f"open({str(marker)!r}, 'w').close()",)),
        "builtins.exec": _Evil(exec, (f"open({str(marker)!r}, 'w').close()",)),
        "subprocess.Popen": _Evil(subprocess.Popen, (["touch", str(marker)],)),
    }


@pytest.mark.parametrize("name", ["os.system", "builtins.eval", "builtins.exec", "subprocess.Popen"])
@pytest.mark.parametrize("protocol", [0, 2, 4])
def test_malicious_global_is_refused_and_nothing_runs(tmp_path, name, protocol):
    marker = tmp_path / "pwned"
    payload = {"v_template": np.zeros((3, 3)), "evil": _marker_payloads(marker)[name]}
    path = tmp_path / "MANO_RIGHT.pkl"
    path.write_bytes(pickle.dumps(payload, protocol=protocol))
    with pytest.raises(UnsafePickleError) as err:
        load_pickle(path)
    message = str(err.value)
    assert str(path) in message
    assert "refused" in message
    # the refused global is named (its module as pickled: posix / __builtin__ / commands ...)
    assert f".{name.split('.')[-1]}'" in message
    assert not marker.exists()


def test_malicious_object_array_in_npz_is_refused(tmp_path):
    marker = tmp_path / "pwned"
    arr = np.empty((), dtype=object)
    arr[()] = _Evil(os.system, (f"touch {marker}",))
    path = tmp_path / "seq.npz"
    np.savez(path, body=arr)
    with pytest.raises(UnsafePickleError, match="seq.npz"):
        load_npz(path)
    assert not marker.exists()


@pytest.mark.parametrize("protocol", range(0, pickle.HIGHEST_PROTOCOL + 1))
def test_numpy_and_sparse_round_trip_every_protocol(tmp_path, protocol):
    rng = np.random.default_rng(protocol)
    data = {
        "f64": rng.normal(size=(7, 3)), "i32": rng.integers(0, 9, (4, 2)).astype(np.int32),
        "u32": np.array([4294967295, 1], dtype=np.uint32), "fortran": np.asfortranarray(rng.normal(size=(3, 5))),
        "scalar": np.float64(2.5), "sparse": scipy.sparse.csc_matrix(rng.normal(size=(4, 6)) * (rng.random((4, 6)) > 0.5)),
        "nested": {"name": "mug", "ids": (1, 2), "tags": {"a", "b"}},
    }
    raw = pickle.dumps(data, protocol=protocol)
    if protocol == 2:
        assert b"_codecs" in raw  # Python 3 writes bytes as _codecs.encode at protocol 2
    path = tmp_path / "plain.pkl"
    path.write_bytes(raw)
    back = load_pickle(path)
    for key in ("f64", "i32", "u32", "fortran"):
        assert back[key].dtype == data[key].dtype
        np.testing.assert_array_equal(back[key], data[key])
    assert back["scalar"] == 2.5
    np.testing.assert_array_equal(back["sparse"].toarray(), data["sparse"].toarray())
    assert back["nested"] == data["nested"]


def test_npz_with_object_arrays_matches_numpy(tmp_path):
    grab_like = {"params": {"transl": np.arange(6.0).reshape(2, 3)}, "vtemp": "tools/s1_rhand.ply"}
    obj = np.empty((), dtype=object)
    obj[()] = grab_like
    path = tmp_path / "mug_pass_1.npz"
    np.savez_compressed(path, rhand=obj, framerate=np.array(120.0), n_frames=np.array(2))
    ours = load_npz(path)
    ref = dict(np.load(path, allow_pickle=True))
    assert set(ours) == set(ref)
    assert ours["framerate"] == 120.0 and ours["n_frames"] == 2
    got = ours["rhand"].item()
    np.testing.assert_array_equal(got["params"]["transl"], grab_like["params"]["transl"])
    assert got["vtemp"] == grab_like["vtemp"]


def test_corrupt_files_give_clear_errors(tmp_path):
    bad = tmp_path / "truncated.pkl"
    bad.write_bytes(pickle.dumps({"a": np.zeros(100)})[:50])
    with pytest.raises(ValueError, match="truncated.pkl"):
        load_pickle(bad)
    not_zip = tmp_path / "broken.npz"
    not_zip.write_bytes(b"not a zip")
    with pytest.raises(ValueError, match="broken.npz"):
        load_npz(not_zip)
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w") as zf:
        zf.writestr("x.npy", b"garbage")
    junk = tmp_path / "junk.npz"
    junk.write_bytes(buf.getvalue())
    with pytest.raises(ValueError, match=r"junk.npz\[x\]"):
        load_npz(junk)
