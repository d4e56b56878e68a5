"""Reading ObMan meta files (real or synthetic) into one-frame records in the OpenCV camera
frame (keys: :mod:`.meta_format`)."""

from __future__ import annotations

import logging
from pathlib import Path
from typing import Callable, Iterator

import numpy as np
import torch

from pipeline.data.obman.hand_fit import check_hand_layer, fit_global_pose, pose_hand
from pipeline.data.obman.meta_format import (ARTICULATIONS, OBMAN_FPS, REQUIRED_KEYS, blender_to_opencv,
                                             dataset_root, obman_to_ours_joints)
from pipeline.data.records import DataFormatError, SequenceRecord
from pipeline.hand.layer import HandModel, load_hand_model
from pipeline.safe_pickle import UnsafePickleError, load_pickle

_log = logging.getLogger(__name__)


def _array(meta: dict, key: str, shapes: tuple[tuple[int, ...], ...], source: Path) -> np.ndarray:
    """meta[key] as float64 with one of ``shapes`` and finite values, else DataFormatError."""
    try:
        value = np.asarray(meta[key], dtype=np.float64)
    except (TypeError, ValueError):
        raise DataFormatError(f"{source}: {key} is not a numeric array "
                              f"(got {type(meta[key]).__name__})") from None
    if value.shape not in shapes:
        expected = " or ".join(str(s) for s in shapes)
        raise DataFormatError(f"{source}: {key} has shape {value.shape}, expected {expected}")
    if not np.isfinite(value).all():
        raise DataFormatError(f"{source}: {key} contains NaN or infinite values")
    return value


def _text(meta: dict, key: str, source: Path) -> str:
    value = meta[key]
    if isinstance(value, bytes):
        value = value.decode("latin1")
    if isinstance(value, np.ndarray) and value.ndim == 0:
        value = value.item()
    if not isinstance(value, str):
        raise DataFormatError(f"{source}: {key} must be a string, got {type(value).__name__}")
    return value


def split_affine(affine: np.ndarray, source: Path | str = "<affine>", tol: float = 1e-4
                 ) -> tuple[np.ndarray, np.ndarray, float]:
    """(4,4) ``[[s R, t], [0, 1]]`` -> (R (3,3), t (3,), s). DataFormatError when the block
    is not a positive multiple of a rotation (relative tolerance ``tol``) or the last row
    is not (0, 0, 0, 1)."""
    if np.abs(affine[3] - [0.0, 0.0, 0.0, 1.0]).max() > tol:
        raise DataFormatError(f"{source}: affine_transform's last row is {affine[3].tolist()}, "
                              "expected [0, 0, 0, 1]")
    block = affine[:3, :3]
    det = np.linalg.det(block)
    if det <= 0:
        raise DataFormatError(f"{source}: affine_transform has determinant {det:.3g} (not a scaled rotation)")
    scale = float(np.cbrt(det))
    rotation = block / scale
    if np.abs(rotation.T @ rotation - np.eye(3)).max() > tol:
        raise DataFormatError(f"{source}: affine_transform's 3x3 block is not a uniformly scaled rotation")
    return rotation, affine[:3, 3].copy(), scale


def _object_mesh(meta: dict, source: Path, shapenet_root: str | Path | None) -> Path:
    class_id, sample_id = _text(meta, "class_id", source), _text(meta, "sample_id", source)
    obj_path = _text(meta, "obj_path", source)
    if shapenet_root is not None:
        mesh = Path(shapenet_root) / class_id / sample_id / "models" / "model_normalized.obj"
    else:
        mesh = Path(obj_path)
        if not mesh.is_absolute():
            mesh = dataset_root(source) / mesh
    if not mesh.is_file():
        hint = "" if shapenet_root is not None else "; for real ObMan pass shapenet_root=<ShapeNetCore.v2 folder>"
        raise DataFormatError(f"{source}: object mesh {mesh} not found (obj_path={obj_path!r}){hint}")
    return mesh


def _load_meta(path: Path) -> dict:
    if not path.is_file():
        raise DataFormatError(f"{path}: ObMan meta file not found")
    try:
        meta = load_pickle(path)
    except UnsafePickleError:
        raise
    except ValueError as exc:  # corrupt stream; the message names the file
        raise DataFormatError(str(exc)) from None
    if not isinstance(meta, dict):
        raise DataFormatError(f"{path}: expected a dict, got {type(meta).__name__}")
    missing = [k for k in REQUIRED_KEYS if k not in meta]
    if missing:
        raise DataFormatError(f"{path}: missing key(s) {', '.join(missing)}")
    return meta


def _read(path: Path, shapenet_root: str | Path | None, model_for_side: Callable[[str], HandModel],
          articulation: str, max_fit_error: float | None) -> tuple[SequenceRecord, float]:
    if articulation not in ARTICULATIONS:
        raise ValueError(f"articulation must be one of {ARTICULATIONS}, got {articulation!r}")
    meta = _load_meta(path)
    side = _text(meta, "side", path)
    if side not in ("right", "left"):
        raise DataFormatError(f"{path}: side must be 'right' or 'left', got {side!r}")
    coords = _array(meta, "coords_3d", ((21, 3),), path)
    hand_pose = _array(meta, "hand_pose", ((48,), (45,)), path)
    pca_pose = _array(meta, "pca_pose", ((45,),), path)
    betas = _array(meta, "shape", ((10,),), path)
    affine = _array(meta, "affine_transform", ((4, 4),), path)
    rot_blender, trans_blender, scale = split_affine(affine, path)
    mesh = _object_mesh(meta, path, shapenet_root)

    model = model_for_side(side)
    if model.side != side:
        raise ValueError(f"{path}: the hand is {side} but the hand model given is {model.side}")
    check_hand_layer(model)
    n_verts = model.v_template.shape[0]
    try:
        verts_shape = np.shape(meta["verts_3d"])
    except ValueError:  # ragged: reported by _array below
        verts_shape = ()
    if len(verts_shape) == 2 and verts_shape[1] == 3 and verts_shape[0] != n_verts:
        raise DataFormatError(f"{path}: verts_3d has {verts_shape[0]} vertices but the hand model has "
                              f"{n_verts}: read it with the hand model the file was made with")
    verts = _array(meta, "verts_3d", ((n_verts, 3),), path)

    flip = blender_to_opencv()
    joints = obman_to_ours_joints(coords) @ flip.T
    if articulation == "hand_pose":
        pose45 = hand_pose[-45:]
    else:
        pose45 = pca_pose @ model.hands_components.double().numpy()
    global_orient, transl = fit_global_pose(model, pose45, betas, joints)
    if max_fit_error is not None:
        fit_verts, fit_joints = pose_hand(model, global_orient, pose45, betas, transl)
        joint_err = np.linalg.norm(fit_joints - joints, axis=1).max()
        vert_err = np.linalg.norm(fit_verts - verts @ flip.T, axis=1).max()
        if max(joint_err, vert_err) > max_fit_error:
            other = ARTICULATIONS[1 - ARTICULATIONS.index(articulation)]
            raise DataFormatError(
                f"{path}: the hand model posed with {articulation!r} misses the stored hand by "
                f"{1000 * joint_err:.1f} mm (joints) / {1000 * vert_err:.1f} mm (vertices), over "
                f"{1000 * max_fit_error:.1f} mm: wrong hand model or pose convention "
                f"(try articulation={other!r})")

    class_id, sample_id = _text(meta, "class_id", path), _text(meta, "sample_id", path)
    split = path.parent.parent.name
    record = SequenceRecord(
        name=f"obman_{split}_{path.stem}",
        source="obman",
        side=side,
        fps=OBMAN_FPS,
        global_orient=global_orient[None],
        hand_pose=pose45[None].copy(),
        transl=transl[None],
        betas=betas,
        hand_template=None,
        object_name=sample_id if sample_id == class_id else f"{class_id}-{sample_id}",
        object_mesh=mesh,
        object_rotation=(flip @ rot_blender)[None],
        object_translation=(flip @ trans_blender)[None],
        joints=joints[None],
        synthetic=bool(meta.get("synthetic", False)),
    )
    return record.validate(path), scale


def _model_loader(hand_model: HandModel | None, hand_model_path: str | Path | None
                  ) -> Callable[[str], HandModel]:
    """side -> HandModel: ``hand_model`` for its own side, else loaded (float64) from
    ``hand_model_path`` once per side."""
    cache: dict[str, HandModel] = {} if hand_model is None else {hand_model.side: hand_model}

    def model_for_side(side: str) -> HandModel:
        if side not in cache:
            if hand_model_path is None:
                have = f"a {hand_model.side}-hand model" if hand_model is not None else "no hand model"
                raise ValueError(f"reading a {side} ObMan hand needs its hand model: got {have}; "
                                 "pass hand_model_path=<MANO_RIGHT.pkl> (the left model is its mirror)")
            cache[side] = load_hand_model(hand_model_path, side=side, dtype=torch.float64)
        return cache[side]

    return model_for_side


def read_obman_meta(path: str | Path, shapenet_root: str | Path | None = None, *,
                    hand_model: HandModel | None = None, hand_model_path: str | Path | None = None,
                    articulation: str = "hand_pose", max_fit_error: float | None = 0.01
                    ) -> tuple[SequenceRecord, float]:
    """Read one ObMan meta pickle into a one-frame record in the **OpenCV camera frame**.

    path: ``<root>/{split}/meta/{idx:08d}.pkl``. shapenet_root: the ShapeNetCore.v2 folder
    (real ObMan: the mesh is ``{shapenet_root}/{class_id}/{sample_id}/models/
    model_normalized.obj``); None: use ``obj_path`` (relative paths against ``<root>``).
    hand_model: the layer for the file's side (45-D, flat_hand_mean=True); else it is
    loaded from hand_model_path. articulation: ``'hand_pose'`` (its last 45 values, our
    writer's convention) or ``'pca_pose'`` (``pca_pose @ hands_components``).
    max_fit_error (m): the refit hand must reproduce the stored joints and vertices this
    well, else DataFormatError (None: no check).

    Returns (record, object_scale): joints (1,21,3) = ``coords_3d`` in our order; hand_pose
    (1,45); global_orient, transl (1,3) from :func:`fit_global_pose` on the joints;
    betas = ``shape``; object_rotation (1,3,3), object_translation (1,3) from
    ``affine_transform`` with the scale divided out, so the object's vertices are
    ``R (object_scale * v) + t`` for the mesh's vertices v.

    Raises DataFormatError naming the file (missing key, wrong shape, NaN, bad side,
    mesh not found, corrupt pickle), UnsafePickleError for a pickle that asks for code.
    """
    return _read(Path(path), shapenet_root, _model_loader(hand_model, hand_model_path),
                 articulation, max_fit_error)


def iter_obman(root: str | Path, split: str, *, shapenet_root: str | Path | None = None,
               hand_model: HandModel | None = None, hand_model_path: str | Path | None = None,
               articulation: str = "hand_pose", max_fit_error: float | None = 0.01,
               skip_bad: bool = False) -> Iterator[tuple[SequenceRecord, float]]:
    """Yield ``(record, object_scale)`` for ``root/{split}/meta/*.pkl`` in sorted order (see
    :func:`read_obman_meta` for the options). A bad file (DataFormatError or
    UnsafePickleError) raises, or with ``skip_bad`` is logged as a one-line warning and
    skipped. Files are read one at a time."""
    meta_dir = Path(root) / split / "meta"
    if not meta_dir.is_dir():
        raise FileNotFoundError(f"{meta_dir}: no ObMan meta folder")
    model_for_side = _model_loader(hand_model, hand_model_path)
    for path in sorted(meta_dir.glob("*.pkl")):
        try:
            item = _read(path, shapenet_root, model_for_side, articulation, max_fit_error)
        except (DataFormatError, UnsafePickleError) as exc:
            if not skip_bad:
                raise
            _log.warning("skipping bad ObMan file %s: %s", path, str(exc).replace("\n", " "))
            continue
        yield item
