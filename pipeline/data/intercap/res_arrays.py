"""Reading an InterCap ``res.pkl`` into per-frame arrays.

The format is known only through third-party loaders, so :func:`load_intercap_arrays` is
tolerant: a dict of per-frame stacks or a list of per-frame dicts; ``(T,1,3)`` or ``(T,3)``;
``body_pose`` ``(T,21,3)`` or ``(T,63)``; ``betas`` ``(n,)``, ``(1,n)`` or ``(T,n)``.

Per-frame values (T frames, 30 fps, metres, radians): ``betas``, ``transl``,
``global_orient``, ``body_pose``, ``left_hand_pose`` / ``right_hand_pose`` (T,k) SMPL-X hand
PCA coefficients (InterCap: k = 12, ``flat_hand_mean=False``), ``ob_pose`` (T,3)
axis-angle and ``ob_trans`` (T,3): object vertices are ``R(ob_pose) v + ob_trans``.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from pipeline.data.records import DataFormatError
from pipeline.safe_pickle import UnsafePickleError, load_pickle

SMPLX_BODY_JOINTS = 21
_ARRAY_KEYS = ("betas", "transl", "global_orient", "body_pose", "left_hand_pose",
               "right_hand_pose", "ob_pose", "ob_trans")


def _frames_to_stacks(frames: list, source: Path) -> dict[str, Any]:
    """A list of per-frame dicts -> dict of (T, ...) stacks (each frame's value flattened)."""
    bad = [i for i, f in enumerate(frames) if not isinstance(f, dict)]
    if bad:
        raise DataFormatError(f"{source}: frame {bad[0]} is a {type(frames[bad[0]]).__name__}, not a dict")
    stacks: dict[str, Any] = {}
    for key in _ARRAY_KEYS:
        present = [key in f for f in frames]
        if not any(present):
            continue
        if not all(present):
            raise DataFormatError(f"{source}: key {key} is missing from frame {present.index(False)}")
        try:
            rows = [np.asarray(f[key], dtype=np.float64).reshape(-1) for f in frames]
            stacks[key] = np.stack(rows)
        except (TypeError, ValueError):
            sizes = sorted({np.size(f[key]) for f in frames})
            raise DataFormatError(f"{source}: {key} differs in size between frames ({sizes})") from None
    return stacks


def _per_frame(value: np.ndarray, key: str, width: int | None, source: Path) -> np.ndarray:
    """Reshape a stack to (T, width) (width None: any), accepting (T,1,w) and (T,a,b) = (T,ab)."""
    if value.ndim < 2:
        raise DataFormatError(f"{source}: {key} has shape {value.shape}, expected (T, {width})")
    value = value.reshape(value.shape[0], -1)
    if width is not None and value.shape[1] != width:
        raise DataFormatError(f"{source}: {key} has shape {value.shape}, expected (T, {width})")
    return value


def load_intercap_arrays(path: str | Path) -> dict[str, np.ndarray]:
    """Read an InterCap ``res.pkl`` (through the restricted unpickler) into stacks.

    Returns float64 arrays: betas (T,n), transl (T,3), global_orient (T,3), body_pose
    (T,63), left_hand_pose and right_hand_pose (T,k) with the same 1 <= k <= 45, ob_pose
    (T,3), ob_trans (T,3). Raises DataFormatError naming the file for a missing key, a
    wrong or inconsistent shape, NaN/inf or an unreadable file; UnsafePickleError for a
    pickle that asks for code.
    """
    path = Path(path)
    if not path.is_file():
        raise DataFormatError(f"{path}: InterCap res.pkl not found")
    try:
        raw = load_pickle(path)
    except UnsafePickleError:
        raise
    except ValueError as exc:
        raise DataFormatError(str(exc)) from None
    if isinstance(raw, (list, tuple)):
        if not raw:
            raise DataFormatError(f"{path}: the list of frames is empty")
        raw = _frames_to_stacks(list(raw), path)
    elif not isinstance(raw, dict):
        raise DataFormatError(f"{path}: expected a dict of arrays or a list of per-frame dicts, "
                              f"got {type(raw).__name__}")
    missing = [k for k in _ARRAY_KEYS if k not in raw]
    if missing:
        raise DataFormatError(f"{path}: missing key(s) {', '.join(missing)}")
    arrays: dict[str, np.ndarray] = {}
    for key in _ARRAY_KEYS:
        try:
            arrays[key] = np.asarray(raw[key], dtype=np.float64)
        except (TypeError, ValueError):
            raise DataFormatError(f"{path}: {key} is not a numeric array") from None
    widths = {"transl": 3, "global_orient": 3, "body_pose": 3 * SMPLX_BODY_JOINTS,
              "ob_pose": 3, "ob_trans": 3, "left_hand_pose": None, "right_hand_pose": None}
    out = {key: _per_frame(arrays[key], key, width, path) for key, width in widths.items()}
    n_frames = out["transl"].shape[0]
    if n_frames == 0:
        raise DataFormatError(f"{path}: sequence has no frames")
    for key, value in out.items():
        if value.shape[0] != n_frames:
            raise DataFormatError(f"{path}: {key} has {value.shape[0]} frames, transl has {n_frames}")
    k_left, k_right = out["left_hand_pose"].shape[1], out["right_hand_pose"].shape[1]
    if k_left != k_right or not 1 <= k_left <= 45:
        raise DataFormatError(f"{path}: hand poses have {k_left} and {k_right} PCA coefficients, "
                              "expected the same number in 1..45 (InterCap: 12)")
    betas = arrays["betas"]
    if betas.ndim == 1:
        betas = betas[None]
    betas = betas.reshape(betas.shape[0], -1)
    if betas.shape[0] == 1:
        betas = np.repeat(betas, n_frames, axis=0)
    if betas.shape[0] != n_frames or betas.shape[1] == 0:
        raise DataFormatError(f"{path}: betas has shape {arrays['betas'].shape}, expected (n,), (1, n) "
                              f"or ({n_frames}, n)")
    out["betas"] = betas
    for key in _ARRAY_KEYS:
        if not np.isfinite(out[key]).all():
            raise DataFormatError(f"{path}: {key} contains NaN or infinite values")
    return {key: out[key] for key in _ARRAY_KEYS}
