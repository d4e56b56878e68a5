"""Restricted unpickling for MANO models and pickle-based datasets.

Every pickle this project reads (MANO ``.pkl``, GRAB ``.npz`` object arrays, ObMan meta
``.pkl``, InterCap ``res.pkl``) goes through :func:`load_pickle` / :func:`load_npz`.
Only the numpy, scipy.sparse and chumpy classes those files contain are admitted (old
module paths included); any other global -- ``os.system``, ``builtins.eval``,
``subprocess.Popen`` -- is refused before anything from the pickle runs.

chumpy is never imported: its classes are replaced by inert stand-ins that keep the
pickled state, and :func:`evaluate_chumpy` turns them into numpy arrays.
"""

from __future__ import annotations

import io
import pickle
import zipfile
from pathlib import Path
from typing import Any

import numpy as np
import numpy.lib.format as npy_format
import scipy.sparse

from pipeline.errors import UserError


class UnsafePickleError(UserError, pickle.UnpicklingError):
    """A pickle asked for a global outside the allow-list."""


class ChumpyStandIn:
    """Holds the pickled ``__dict__`` of a chumpy object without running chumpy."""

    chumpy_class = "Ch"

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        self.state: dict = {}

    def __setstate__(self, state: Any) -> None:
        self.state = dict(state) if isinstance(state, dict) else {"_raw": state}

    def __repr__(self) -> str:
        return f"<chumpy {self.chumpy_class} stand-in: {sorted(self.state)}>"


def _stand_in(name: str) -> type:
    return type(name, (ChumpyStandIn,), {"chumpy_class": name})


def _numpy_core(name: str) -> Any:
    """Look up a numpy internal under its numpy 2 home, falling back to numpy 1's."""
    core = getattr(np, "_core", None) or np.core
    module, _, attr = name.rpartition(".")
    return getattr(getattr(core, module), attr)


def _allowed_globals() -> dict[tuple[str, str], Any]:
    """The allow-list: (module, name) -> object. Built per call, never mutated globally."""
    allowed: dict[tuple[str, str], Any] = {}
    for core in ("numpy.core", "numpy._core"):
        allowed[(f"{core}.multiarray", "_reconstruct")] = _numpy_core("multiarray._reconstruct")
        allowed[(f"{core}.multiarray", "scalar")] = _numpy_core("multiarray.scalar")
        allowed[(f"{core}.numeric", "_frombuffer")] = _numpy_core("numeric._frombuffer")
    allowed[("numpy", "ndarray")] = np.ndarray
    allowed[("numpy", "dtype")] = np.dtype
    for dtype_name in ("Float64DType", "Float32DType", "Int64DType", "Int32DType", "UInt32DType",
                       "UInt64DType", "UInt8DType", "Int8DType", "Int16DType", "UInt16DType",
                       "BoolDType", "Float16DType", "ObjectDType", "StrDType", "BytesDType"):
        if hasattr(np, "dtypes") and hasattr(np.dtypes, dtype_name):
            allowed[("numpy.dtypes", dtype_name)] = getattr(np.dtypes, dtype_name)
    # Python 3 pickles at protocol <= 2 write bytes as _codecs.encode(str, 'latin1').
    allowed[("_codecs", "encode")] = _latin1_encode
    # Protocol 0/1 pickles of new-style classes, and plain containers.
    allowed[("copy_reg", "_reconstructor")] = _reconstructor
    allowed[("copyreg", "_reconstructor")] = _reconstructor
    for mod in ("__builtin__", "builtins"):
        allowed[(mod, "object")] = object
        allowed[(mod, "set")] = set
        allowed[(mod, "frozenset")] = frozenset
        allowed[(mod, "slice")] = slice
        allowed[(mod, "complex")] = complex
    sparse_classes = {
        "csc_matrix": scipy.sparse.csc_matrix, "csr_matrix": scipy.sparse.csr_matrix,
        "coo_matrix": scipy.sparse.coo_matrix, "csc_array": scipy.sparse.csc_array,
        "csr_array": scipy.sparse.csr_array, "coo_array": scipy.sparse.coo_array,
    }
    for cls_name, cls in sparse_classes.items():
        short = cls_name.split("_")[0]
        for mod in ("scipy.sparse", f"scipy.sparse.{short}", f"scipy.sparse._{short}",
                    "scipy.sparse._arrays"):
            allowed[(mod, cls_name)] = cls
    for mod, names in {
        "chumpy.ch": ("Ch",),
        "chumpy.reordering": ("Select",),
    }.items():
        for name in names:
            allowed[(mod, name)] = _stand_in(name)
    return allowed


def _latin1_encode(text: str, encoding: str = "latin1") -> bytes:
    if encoding not in ("latin1", "latin-1"):
        raise UnsafePickleError(f"_codecs.encode with encoding {encoding!r} is not admitted")
    return text.encode("latin1")


def _reconstructor(cls: type, base: type, state: Any) -> Any:
    if base is object:
        return object.__new__(cls)
    return base.__new__(cls, state)


class _RestrictedUnpickler(pickle.Unpickler):
    def __init__(self, file: io.BufferedIOBase, source: str, **kwargs: Any) -> None:
        super().__init__(file, **kwargs)
        self._source = source
        self._allowed = _allowed_globals()

    def find_class(self, module: str, name: str) -> Any:
        try:
            return self._allowed[(module, name)]
        except KeyError:
            raise UnsafePickleError(
                f"{self._source}: refused to load global '{module}.{name}' "
                "(only numpy, scipy.sparse and chumpy data classes are allowed); nothing was run"
            ) from None

    def persistent_load(self, pid: Any) -> Any:
        raise UnsafePickleError(f"{self._source}: persistent ids are not allowed")


def loads(data: bytes, source: str = "<bytes>") -> Any:
    """Unpickle ``data`` with the restricted allow-list (``encoding='latin1'``, as Python 2 files need)."""
    return _RestrictedUnpickler(io.BytesIO(data), source, encoding="latin1").load()


def load_pickle(path: str | Path) -> Any:
    """Read a pickle file through the restricted unpickler.

    Raises UnsafePickleError (a refused global) or ValueError (a corrupt file), each naming
    the file.
    """
    path = Path(path)
    data = path.read_bytes()
    try:
        return loads(data, str(path))
    except UnsafePickleError:
        raise
    except Exception as exc:  # truncated or corrupt stream
        raise ValueError(f"{path}: not a readable pickle ({type(exc).__name__}: {exc})") from None


def load_npz(path: str | Path) -> dict[str, Any]:
    """Read every array of an ``.npz``; object arrays are unpickled with the allow-list.

    Equivalent to ``dict(np.load(path, allow_pickle=True))`` without trusting the file.
    """
    path = Path(path)
    out: dict[str, Any] = {}
    try:
        archive = zipfile.ZipFile(path)
    except (zipfile.BadZipFile, OSError) as exc:
        raise ValueError(f"{path}: not a readable .npz archive ({exc})") from None
    with archive:
        for member in archive.namelist():
            key = member[:-4] if member.endswith(".npy") else member
            with archive.open(member) as fp:
                out[key] = _read_npy_member(fp, f"{path}[{key}]")
    return out


def _read_npy_member(fp: Any, source: str) -> np.ndarray:
    try:
        version = npy_format.read_magic(fp)
        if version == (1, 0):
            shape, fortran, dtype = npy_format.read_array_header_1_0(fp)
        else:
            shape, fortran, dtype = npy_format.read_array_header_2_0(fp)
    except ValueError as exc:
        raise ValueError(f"{source}: not a .npy array ({exc})") from None
    if dtype.hasobject:
        arr = loads(fp.read(), source)
        if not isinstance(arr, np.ndarray):
            raise ValueError(f"{source}: object payload is {type(arr).__name__}, not an array")
        return arr
    count = int(np.prod(shape)) if shape else 1
    data = fp.read(count * dtype.itemsize)
    if len(data) != count * dtype.itemsize:
        raise ValueError(f"{source}: truncated array data")
    arr = np.frombuffer(data, dtype=dtype, count=count)
    return arr.reshape(shape, order="F" if fortran else "C").copy()


def evaluate_chumpy(value: Any) -> Any:
    """Turn chumpy stand-ins (recursively) into numpy arrays; other values pass through.

    Supports the chumpy classes found in MANO/SMPL files: ``Ch`` (its ``x``) and
    ``Select`` (``a.ravel()[idxs]`` reshaped to ``preferred_shape``).
    """
    if not isinstance(value, ChumpyStandIn):
        return value
    state = value.state
    kind = value.chumpy_class
    if kind == "Ch":
        return np.asarray(evaluate_chumpy(state["x"]))
    if kind == "Select":
        arr = np.asarray(evaluate_chumpy(state["a"])).ravel()[np.asarray(state["idxs"])]
        shape = state.get("preferred_shape")
        return arr.reshape(shape) if shape is not None else arr
    raise ValueError(f"unsupported chumpy class {kind!r} in model file")
