"""Reading and writing MANO-format hand model files.

Reads the official pickle (Python 2, chumpy ``shapedirs``) without chumpy, plain-numpy
pickles at any protocol, and ``.npz`` archives -- all through the restricted unpickler.
Writes a plain-numpy pickle that ``smplx.MANO`` loads.
"""

from __future__ import annotations

import pickle
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import scipy.sparse

from pipeline.atomic import atomic_write_bytes
from pipeline.errors import UserError
from pipeline.hand.kinematic_tree import NUM_MANO_JOINTS, PARENTS_16, SMPLX_TIP_VERTEX_IDS
from pipeline.safe_pickle import evaluate_chumpy, load_npz, load_pickle

REQUIRED_KEYS = ("v_template", "f", "shapedirs", "J_regressor", "weights", "kintree_table")
# keys under which a file may store its fingertip vertex ids (thumb, index, middle, ring, pinky)
TIP_KEYS = ("tip_vertex_ids", "fingertip_vertex_ids", "tips")


class HandModelFileError(UserError, ValueError):
    """A hand model file is missing a key, has a wrong shape, or cannot be read."""


@dataclass(frozen=True)
class HandModelData:
    """The arrays of a MANO-format right-hand model (float64, metres).

    v_template (V,3); faces (F,3) int64; shapedirs (V,3,S); posedirs (V,3,135);
    j_regressor (16,V) dense; weights (V,16); parents (16,) with parents[0] = -1;
    joints (16,3) rest joints as stored (``J``); hands_components (45,45) rows = PCA
    directions; hands_mean (45,); tip_vertex_ids (5,) in thumb, index, middle, ring, pinky
    order; extra: other stored arrays (e.g. ``hands_coeffs``).
    """

    v_template: np.ndarray
    faces: np.ndarray
    shapedirs: np.ndarray
    posedirs: np.ndarray
    j_regressor: np.ndarray
    weights: np.ndarray
    parents: np.ndarray
    joints: np.ndarray
    hands_components: np.ndarray
    hands_mean: np.ndarray
    tip_vertex_ids: np.ndarray
    extra: dict = field(default_factory=dict)

    @property
    def num_vertices(self) -> int:
        return self.v_template.shape[0]


def read_hand_model(path: str | Path) -> HandModelData:
    """Load any MANO-format file (``.pkl`` or ``.npz``) into :class:`HandModelData`.

    Raises HandModelFileError naming the file on a missing key, a wrong shape or NaN, and
    UnsafePickleError if the pickle asks for a global outside the allow-list.
    """
    path = Path(path)
    if not path.is_file():
        raise HandModelFileError(f"{path}: hand model file not found")
    suffix = path.suffix.lower()
    if suffix == ".npz":
        raw = load_npz(path)
    elif suffix in (".pkl", ".pickle"):
        raw = load_pickle(path)
    else:
        raise HandModelFileError(f"{path}: unknown hand model format {suffix!r} (use .pkl or .npz)")
    if not isinstance(raw, dict):
        raise HandModelFileError(f"{path}: expected a dict of arrays, got {type(raw).__name__}")
    return _from_raw(raw, path)


def _from_raw(raw: dict[str, Any], path: Path) -> HandModelData:
    raw = {k: _unwrap(evaluate_chumpy(v)) for k, v in raw.items()}
    missing = [k for k in REQUIRED_KEYS if k not in raw]
    if missing:
        raise HandModelFileError(f"{path}: missing key(s) {', '.join(missing)}")

    def arr(key: str, dtype=np.float64) -> np.ndarray:
        try:
            return np.asarray(raw[key], dtype=dtype)
        except (TypeError, ValueError) as exc:
            raise HandModelFileError(f"{path}: key {key!r} is not numeric ({exc})") from None

    v_template = arr("v_template")
    n_verts = v_template.shape[0] if v_template.ndim == 2 else -1
    _check_shape(path, "v_template", v_template, (n_verts, 3))
    faces = arr("f", np.int64)
    _check_shape(path, "f", faces, (-1, 3))
    if faces.size and (faces.min() < 0 or faces.max() >= n_verts):
        raise HandModelFileError(f"{path}: faces index vertices outside 0..{n_verts - 1}")
    shapedirs = arr("shapedirs")
    _check_shape(path, "shapedirs", shapedirs, (n_verts, 3, -1))
    num_pose = 9 * (NUM_MANO_JOINTS - 1)
    posedirs = arr("posedirs") if "posedirs" in raw else np.zeros((n_verts, 3, num_pose))
    _check_shape(path, "posedirs", posedirs, (n_verts, 3, num_pose))
    j_regressor = _dense(raw["J_regressor"], path)
    _check_shape(path, "J_regressor", j_regressor, (NUM_MANO_JOINTS, n_verts))
    weights = arr("weights")
    _check_shape(path, "weights", weights, (n_verts, NUM_MANO_JOINTS))
    kintree = arr("kintree_table", np.int64)
    _check_shape(path, "kintree_table", kintree, (2, NUM_MANO_JOINTS))
    parents = kintree[0].copy()
    parents[0] = -1
    if tuple(parents.tolist()) != PARENTS_16:
        raise HandModelFileError(f"{path}: kintree_table is not MANO's joint tree: {parents.tolist()}")
    joints = arr("J") if "J" in raw else j_regressor @ v_template
    _check_shape(path, "J", joints, (NUM_MANO_JOINTS, 3))
    hands_components = arr("hands_components") if "hands_components" in raw else np.eye(45)
    _check_shape(path, "hands_components", hands_components, (-1, 45))
    hands_mean = arr("hands_mean") if "hands_mean" in raw else np.zeros(45)
    _check_shape(path, "hands_mean", hands_mean, (45,))
    tip_key = next((k for k in TIP_KEYS if k in raw), None)
    tips = arr(tip_key, np.int64) if tip_key else np.asarray(SMPLX_TIP_VERTEX_IDS, np.int64)
    _check_shape(path, tip_key or "tip_vertex_ids", tips, (5,))
    if tips.min() < 0 or tips.max() >= n_verts:
        raise HandModelFileError(
            f"{path}: fingertip vertex ids {tips.tolist()} outside the mesh's {n_verts} vertices"
            + ("" if tip_key else " (the file stores none; the smplx defaults need MANO's 778-vertex mesh)"))
    for name, value in (("v_template", v_template), ("shapedirs", shapedirs), ("posedirs", posedirs),
                        ("J_regressor", j_regressor), ("weights", weights)):
        if not np.isfinite(value).all():
            raise HandModelFileError(f"{path}: {name} contains NaN or infinite values")
    known = set(REQUIRED_KEYS) | {"posedirs", "J", "hands_components", "hands_mean", *TIP_KEYS}
    extra = {k: v for k, v in raw.items() if k not in known}
    return HandModelData(v_template, faces, shapedirs, posedirs, j_regressor, weights, parents,
                         joints, hands_components, hands_mean, tips, extra)


def _unwrap(value: Any) -> Any:
    """0-d object arrays (as ``.npz`` stores sparse matrices or strings) -> their item."""
    if isinstance(value, np.ndarray) and value.dtype == object and value.ndim == 0:
        return value.item()
    return value


def _dense(value: Any, path: Path) -> np.ndarray:
    """A J_regressor stored dense, as a scipy sparse matrix, or as an old-scipy state dict."""
    if scipy.sparse.issparse(value):
        try:
            return np.asarray(value.toarray(), dtype=np.float64)
        except Exception:  # sparse object restored from an old scipy layout: rebuild it
            state = vars(value)
            shape = state.get("_shape") or state.get("shape")
            rebuilt = scipy.sparse.csc_matrix(
                (state["data"], state["indices"], state["indptr"]), shape=shape)
            if value.__class__.__name__.startswith("csr"):
                rebuilt = scipy.sparse.csr_matrix(
                    (state["data"], state["indices"], state["indptr"]), shape=shape)
            return rebuilt.toarray().astype(np.float64)
    try:
        return np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise HandModelFileError(f"{path}: J_regressor is not a matrix ({exc})") from None


def _check_shape(path: Path, key: str, value: np.ndarray, expected: tuple[int, ...]) -> None:
    ok = value.ndim == len(expected) and all(e == -1 or e == s for e, s in zip(expected, value.shape))
    if not ok:
        want = "(" + ", ".join("*" if e == -1 else str(e) for e in expected) + ")"
        raise HandModelFileError(f"{path}: {key} has shape {value.shape}, expected {want}")


def to_mano_dict(data: HandModelData) -> dict[str, Any]:
    """The plain-numpy dict in the official MANO layout (what ``smplx.MANO`` reads)."""
    kintree = np.stack([data.parents, np.arange(NUM_MANO_JOINTS)]).astype(np.int64)
    kintree[0, 0] = 4294967295  # the official file's root marker
    out = {
        "v_template": data.v_template, "f": data.faces.astype(np.uint32),
        "shapedirs": data.shapedirs, "posedirs": data.posedirs,
        "J_regressor": scipy.sparse.csc_matrix(data.j_regressor),
        "weights": data.weights, "kintree_table": kintree, "J": data.joints,
        "hands_components": data.hands_components, "hands_mean": data.hands_mean,
        "tip_vertex_ids": data.tip_vertex_ids.astype(np.int64),
        "bs_style": "lbs", "bs_type": "lrotmin",
    }
    out.update(data.extra)
    return out


def write_hand_model(data: HandModelData, path: str | Path) -> Path:
    """Write ``data`` as a MANO-format pickle (protocol 4), atomically."""
    path = Path(path)
    atomic_write_bytes(path, pickle.dumps(to_mano_dict(data), protocol=4))
    return path

