"""Test helper: write pickles the way Python 2 wrote the official MANO file.

Python 2's ``str`` becomes BINSTRING (Python 3 reads it back as latin-1 text), module
paths are the old ones (``numpy.core.multiarray``, ``scipy.sparse.csc``, ``__builtin__``),
and chumpy objects appear as ``chumpy.ch.Ch`` / ``chumpy.reordering.Select`` instances
whose state is their ``__dict__`` -- without chumpy installed anywhere.
"""

from __future__ import annotations

import io
import pickle
import struct

import numpy as np

_OLD_MODULES = {
    "numpy._core.multiarray": "numpy.core.multiarray",
    "numpy._core.numeric": "numpy.core.numeric",
    "builtins": "__builtin__",
    "copyreg": "copy_reg",
}


class _Py2Pickler(pickle._Pickler):
    dispatch = pickle._Pickler.dispatch.copy()

    def _save_py2_str(self, obj) -> None:
        data = obj if isinstance(obj, bytes) else obj.encode("latin1")
        if len(data) < 256:
            self.write(pickle.SHORT_BINSTRING + bytes([len(data)]) + data)
        else:
            self.write(pickle.BINSTRING + struct.pack("<i", len(data)) + data)
        self.memoize(obj)

    dispatch[bytes] = _save_py2_str
    dispatch[str] = _save_py2_str

    def save_global(self, obj, name=None) -> None:
        module = getattr(obj, "__module__", None)
        name = name or obj.__qualname__
        module = _OLD_MODULES.get(module, module)
        self.write(pickle.GLOBAL + module.encode() + b"\n" + name.encode() + b"\n")
        self.memoize(obj)


def _fake_class(module: str, name: str) -> type:
    cls = type(name, (), {})
    cls.__module__ = module
    cls.__qualname__ = name
    return cls


ChumpyCh = _fake_class("chumpy.ch", "Ch")
ChumpySelect = _fake_class("chumpy.reordering", "Select")
OldCscMatrix = _fake_class("scipy.sparse.csc", "csc_matrix")


def chumpy_select(full: np.ndarray, keep: int) -> object:
    """A chumpy Select of the first ``keep`` entries of the last axis of a Ch over ``full``."""
    ch = ChumpyCh()
    ch.__dict__.update({"x": full, "_dirty_vars": set()})
    idxs = np.arange(full.size).reshape(full.shape)[..., :keep].ravel()
    sel = ChumpySelect()
    sel.__dict__.update({"a": ch, "idxs": idxs, "preferred_shape": full.shape[:-1] + (keep,),
                         "_dirty_vars": set()})
    return sel


def old_csc(dense: np.ndarray) -> object:
    """A csc matrix pickled as old scipy did: class scipy.sparse.csc.csc_matrix, state dict."""
    import scipy.sparse

    m = scipy.sparse.csc_matrix(dense)
    obj = OldCscMatrix()
    obj.__dict__.update({"_shape": m.shape, "indptr": m.indptr, "indices": m.indices,
                         "data": m.data, "format": "csc", "maxprint": 50})
    return obj


def dumps_py2(obj) -> bytes:
    buf = io.BytesIO()
    _Py2Pickler(buf, protocol=2).dump(obj)
    return buf.getvalue()
