"""Reading the files a user gives ``gears evaluate`` and ``gears predict``: npz hand sequences and
trajectories (the object mesh: :func:`pipeline.data.mesh_file.read_mesh`).

Every problem is a :class:`DataFormatError` naming the file (the CLI prints it on one line).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from pipeline.data.records import DataFormatError
from pipeline.geometry.rotations import axis_angle_to_matrix


def load_npz(path: Path) -> dict[str, np.ndarray]:
    """The arrays of an npz file (no pickles); DataFormatError naming the file otherwise."""
    if not path.is_file():
        raise DataFormatError(f"{path}: file not found")
    try:
        with np.load(path, allow_pickle=False) as data:
            return {k: data[k] for k in data.files}
    except (ValueError, OSError) as exc:
        raise DataFormatError(f"{path}: not a readable npz archive of plain arrays ({exc})") from None


def checked_array(data: dict, key: str, path: Path, shape: tuple, dtype=np.float64) -> np.ndarray:
    """data[key] checked against ``shape`` (None = any size) and for NaN."""
    if key not in data:
        raise DataFormatError(f"{path}: missing key '{key}'")
    arr = np.asarray(data[key])
    if arr.ndim != len(shape) or any(s is not None and s != n for s, n in zip(shape, arr.shape)):
        want = "(" + ", ".join("*" if s is None else str(s) for s in shape) + ")"
        raise DataFormatError(f"{path}: '{key}' has shape {arr.shape}, expected {want}")
    if arr.dtype.kind not in "fiu":
        raise DataFormatError(f"{path}: '{key}' is not numeric ({arr.dtype})")
    arr = arr.astype(dtype)
    if arr.dtype.kind == "f" and not np.isfinite(arr).all():
        raise DataFormatError(f"{path}: '{key}' contains NaN or infinite values")
    return arr


def read_hand_sequence(path: str | Path, frames: int | None = None,
                       vertices: int | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """(vertices (T,V,3), joints (T,21,3), faces (F,3) or None) from an npz; metres.
    ``frames`` / ``vertices``: the T and V it must have (None: any)."""
    path = Path(path)
    data = load_npz(path)
    verts = checked_array(data, "vertices", path, (frames, vertices, 3))
    joints = checked_array(data, "joints", path, (verts.shape[0], 21, 3))
    faces = checked_array(data, "faces", path, (None, 3), np.int64) if "faces" in data else None
    if faces is not None and (faces.min() < 0 or faces.max() >= verts.shape[1]):
        raise DataFormatError(f"{path}: 'faces' index vertices outside 0..{verts.shape[1] - 1}")
    return verts, joints, faces


def read_trajectory(path: str | Path, frames: int) -> tuple[np.ndarray, np.ndarray]:
    """Object poses (R (T,3,3), t (T,3)) from ``object_orient`` (T,3) axis-angle and
    ``object_transl`` (T,3) metres: object vertices at frame t are ``R_t v + t_t``."""
    path = Path(path)
    data = load_npz(path)
    orient = checked_array(data, "object_orient", path, (frames, 3))
    transl = checked_array(data, "object_transl", path, (frames, 3))
    return axis_angle_to_matrix(orient), transl
