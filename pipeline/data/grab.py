"""GRAB's file layout: reading sequences, and writing them (for the synthetic default).

Layout (paths in files are relative to the GRAB root, the parent of ``grab/``)::

    grab/s1..s10/{obj}_{intent}[_n].npz
    tools/subject_meshes/{gender}/{sbj}_rhand.ply, {sbj}_lhand.ply
    tools/object_meshes/contact_meshes/{obj}.ply

Every npz key is a 0-d array (``np.load(f, allow_pickle=True)[k].item()``). Hands:
``rhand``/``lhand`` = {params: {global_orient, hand_pose (24 PCA), transl, fullpose (45)},
vtemp}. Object: {params: {transl, global_orient}, object_mesh}; object vertices at frame t
are ``v @ rodrigues(global_orient[t]) + transl[t]`` (row vector times R) -- converted here,
once, to the column convention ``R_t v + t_t`` with ``R_t = rodrigues(...)^T``.
``contact['object']`` (T, n_object_vertices): 0 = none, else a body-part id: 21 and 26-40
the left hand, 22 and 41-55 the right (SMPL-X joint index + 1).
"""

from __future__ import annotations

import io
import logging
import os
import zipfile
from pathlib import Path
from typing import Any, Iterator

import numpy as np
import numpy.lib.format as npy_format
import trimesh

from pipeline.atomic import atomic_path
from pipeline.data.records import DataFormatError, SequenceRecord
from pipeline.data.splits import object_name_from_stem
from pipeline.geometry.rotations import axis_angle_to_matrix, matrix_to_axis_angle
from pipeline.safe_pickle import UnsafePickleError, load_npz

log = logging.getLogger(__name__)

GRAB_FPS = 120.0
RIGHT_HAND_IDS = (22,) + tuple(range(41, 56))
LEFT_HAND_IDS = (21,) + tuple(range(26, 41))


def hand_part_id(side: str, joint: int) -> int:
    """GRAB body-part id of MANO joint 0..15 of a hand (0 = wrist/palm)."""
    ids = RIGHT_HAND_IDS if side == "right" else LEFT_HAND_IDS
    return ids[joint]


def grab_root_of(npz_path: Path) -> Path:
    """The GRAB root of ``root/grab/sN/file.npz`` (the links in the path are not followed: a
    file that links into a cache, as DVC's symlink cache type makes, keeps its tree's root)."""
    return Path(os.path.abspath(npz_path)).parent.parent.parent


def _item(data: dict, key: str, path: Path) -> Any:
    if key not in data:
        raise DataFormatError(f"{path}: missing key '{key}'")
    value = data[key]
    return value.item() if isinstance(value, np.ndarray) and value.ndim == 0 else value


def _get(d: Any, keys: tuple[str, ...], path: Path) -> Any:
    cur = d
    for i, k in enumerate(keys):
        if not isinstance(cur, dict) or k not in cur:
            raise DataFormatError(f"{path}: missing key '{'.'.join(keys[: i + 1])}'")
        cur = cur[k]
    return cur


def _array(d: Any, keys: tuple[str, ...], path: Path, shape: tuple[int, ...]) -> np.ndarray:
    value = _get(d, keys, path)
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise DataFormatError(f"{path}: '{'.'.join(keys)}' is not numeric") from None
    if arr.ndim != len(shape) or any(e not in (-1, s) for e, s in zip(shape, arr.shape)):
        raise DataFormatError(f"{path}: '{'.'.join(keys)}' has shape {arr.shape}, expected "
                              f"({', '.join('T' if e == -1 else str(e) for e in shape)})")
    if not np.isfinite(arr).all():
        raise DataFormatError(f"{path}: '{'.'.join(keys)}' contains NaN or infinite values")
    return arr


def read_grab_sequence(path: str | Path, side: str) -> SequenceRecord:
    """One hand of a GRAB sequence file as a :class:`SequenceRecord` (raw frame rate).

    The subject's hand template (``vtemp``) and the object mesh are resolved against the
    GRAB root; a missing file is a DataFormatError naming both.
    """
    path = Path(path)
    if side not in ("right", "left"):
        raise ValueError(f"side must be 'right' or 'left', got {side!r}")
    try:
        data = load_npz(path)
    except UnsafePickleError:
        raise
    except (ValueError, OSError) as exc:
        raise DataFormatError(str(exc)) from None
    root = grab_root_of(path)
    hand = _item(data, "rhand" if side == "right" else "lhand", path)
    obj = _item(data, "object", path)
    fps = float(np.asarray(_item(data, "framerate", path)))
    global_orient = _array(hand, ("params", "global_orient"), path, (-1, 3))
    t = len(global_orient)
    fullpose = _array(hand, ("params", "fullpose"), path, (t, 45))
    transl = _array(hand, ("params", "transl"), path, (t, 3))
    obj_orient = _array(obj, ("params", "global_orient"), path, (t, 3))
    obj_transl = _array(obj, ("params", "transl"), path, (t, 3))
    vtemp_path = root / str(_get(hand, ("vtemp",), path))
    mesh_path = root / str(_get(obj, ("object_mesh",), path))
    for p, what in ((vtemp_path, "hand template"), (mesh_path, "object mesh")):
        if not p.is_file():
            raise DataFormatError(f"{path}: {what} not found: {p}")
    template = np.asarray(trimesh.load(vtemp_path, process=False).vertices, dtype=np.float64)
    contact = None
    if "contact" in data:
        c = _item(data, "contact", path)
        if isinstance(c, dict) and "object" in c:
            contact = np.asarray(c["object"]).astype(np.int16)
            if contact.ndim != 2 or contact.shape[0] != t:
                raise DataFormatError(f"{path}: 'contact.object' has shape {contact.shape}, expected (T, n)")
    obj_name = str(_item(data, "obj_name", path)) if "obj_name" in data else object_name_from_stem(path.stem)
    subject = str(_item(data, "sbj_id", path)) if "sbj_id" in data else path.parent.name
    record = SequenceRecord(
        name=f"{path.parent.name}/{path.stem}", source="grab", side=side, fps=fps,
        global_orient=global_orient, hand_pose=fullpose, transl=transl, betas=None,
        hand_template=template, object_name=obj_name, object_mesh=mesh_path,
        # GRAB: v @ R + t  ->  column convention R^T v + t
        object_rotation=np.swapaxes(axis_angle_to_matrix(obj_orient), -1, -2),
        object_translation=obj_transl, contact=contact, subject=subject,
        synthetic=bool(np.asarray(data["synthetic"]).item()) if "synthetic" in data else False,
    )
    return record.validate(path)


def iter_grab(root: str | Path, sides: tuple[str, ...] = ("right", "left"),
              skip_bad: bool = False) -> Iterator[SequenceRecord]:
    """Records of every ``root/grab/s*/*.npz`` (sorted), one per requested hand.

    A bad file stops the iteration with its error, unless ``skip_bad``: then it is logged
    (one line naming the file) and skipped.
    """
    files = sorted(Path(root).glob("grab/s*/*.npz"))
    if not files:
        raise FileNotFoundError(f"{root}: no GRAB sequences under grab/s*/*.npz")
    for f in files:
        for side in sides:
            try:
                yield read_grab_sequence(f, side)
            except (DataFormatError, UnsafePickleError) as exc:
                if not skip_bad:
                    raise
                log.warning("skipping %s", exc)
                break


def write_npz_deterministic(path: str | Path, arrays: dict[str, Any]) -> None:
    """``np.savez_compressed`` with fixed zip timestamps (same content -> same bytes), atomic.

    dict and str values are stored as 0-d object / unicode arrays, as GRAB does.
    """
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", compression=zipfile.ZIP_DEFLATED) as zf:
        for key, value in arrays.items():
            arr = np.array(value, dtype=object) if isinstance(value, dict) else np.asanyarray(value)
            member = io.BytesIO()
            npy_format.write_array(member, arr, allow_pickle=True)
            info = zipfile.ZipInfo(f"{key}.npy", date_time=(1980, 1, 1, 0, 0, 0))
            info.compress_type = zipfile.ZIP_DEFLATED
            zf.writestr(info, member.getvalue())
    with atomic_path(path) as tmp:
        tmp.write_bytes(buf.getvalue())


def grab_hand_entry(global_orient: np.ndarray, fullpose: np.ndarray, transl: np.ndarray,
                    components: np.ndarray, vtemp_rel: str) -> dict:
    """A GRAB ``rhand``/``lhand`` dict; ``hand_pose`` = the 24 PCA coefficients of fullpose
    (projection onto the model's first 24 orthonormal components; fullpose is exact)."""
    return {"params": {"global_orient": global_orient.astype(np.float32),
                       "hand_pose": (fullpose @ components[:24].T).astype(np.float32),
                       "transl": transl.astype(np.float32), "fullpose": fullpose.astype(np.float32)},
            "vtemp": vtemp_rel}


def grab_object_entry(rotation: np.ndarray, translation: np.ndarray, mesh_rel: str, key: str) -> dict:
    """A GRAB ``object``/``table`` dict from column-convention poses (T,3,3), (T,3)."""
    orient = matrix_to_axis_angle(np.swapaxes(rotation, -1, -2))  # GRAB stores R^T
    return {"params": {"global_orient": orient.astype(np.float32), "transl": translation.astype(np.float32)},
            key: mesh_rel}
