"""InterCap sequences: ``<root>/Res/{sub:02d}/{obj:02d}/Seg_k/res.pkl``.

InterCap ships SMPL-X body fits, so the hand's wrist (position and global rotation) comes
from posing SMPL-X: reading a sequence needs the SMPL-X model files (licensed, not
bundled) and says so when they are missing. The format is known only through third-party
loaders, so :func:`load_intercap_arrays` is tolerant: a dict of per-frame stacks or a list
of per-frame dicts; ``(T,1,3)`` or ``(T,3)``; ``body_pose`` ``(T,21,3)`` or ``(T,63)``;
``betas`` ``(n,)``, ``(1,n)`` or ``(T,n)``.

Per-frame values (T frames, 30 fps, metres, radians): ``betas``, ``transl``,
``global_orient``, ``body_pose``, ``left_hand_pose`` / ``right_hand_pose`` (T,k) SMPL-X hand
PCA coefficients (InterCap: k = 12, ``flat_hand_mean=False``), ``ob_pose`` (T,3)
axis-angle and ``ob_trans`` (T,3): object vertices are ``R(ob_pose) v + ob_trans``.
Objects: ``<root>/objs/{obj:02d}.ply``, ids 1..10 = :data:`INTERCAP_OBJECTS`.

Conversion to a :class:`SequenceRecord` (our MANO conventions):
- hand_pose (T,45): the SMPL-X hand articulation actually applied,
  ``coeffs @ hand_components[:k] + hand_mean`` (a ``flat_hand_mean=True`` pose).
- global_orient: the SMPL-X wrist's global rotation (the product of the local rotations
  from the pelvis down). This takes the SMPL-X hand's rest frame to be the MANO
  template's, which holds since SMPL-X's hands are MANO's (a left hand's parameters go to
  our left model, the mirrored right one).
- transl: puts the hand model's wrist joint (zero betas) on the SMPL-X wrist:
  ``wrist - j0``; betas are zeros (InterCap has no MANO shape).
- joints (T,21,3): SMPL-X's own hand joints (wrist, 15 finger joints, 5 fingertip
  vertices) in our order -- the subject's real hand, which the zero-shape hand model only
  approximates.
"""

from __future__ import annotations

import tempfile
from pathlib import Path
from typing import Any

import numpy as np
import scipy.sparse
import torch

from pipeline.data.records import DataFormatError, SequenceRecord
from pipeline.geometry.rotations import axis_angle_to_matrix, matrix_to_axis_angle
from pipeline.hand.layer import HandModel, load_hand_model
from pipeline.safe_pickle import UnsafePickleError, evaluate_chumpy, load_npz, load_pickle

INTERCAP_OBJECTS = ("suitcase", "skateboard", "soccerball", "umbrella", "racket", "toolbox",
                    "chair", "bottle", "cup", "stool")
INTERCAP_FPS = 30.0
# Subject genders as used by a third-party InterCap loader; pass ``gender=`` to override.
SUBJECT_GENDERS = {"01": "male", "02": "male", "03": "female", "04": "male", "05": "male",
                   "06": "female", "07": "female", "08": "female", "09": "female", "10": "male"}

# SMPL-X joint indices: wrists, first finger joint of each hand (15 each, MANO order:
# index, middle, pinky, ring, thumb, base to tip).
SMPLX_WRIST = {"left": 20, "right": 21}
SMPLX_HAND_START = {"left": 25, "right": 40}
SMPLX_BODY_JOINTS = 21
_TIP_ORDER = ("thumb", "index", "middle", "ring", "pinky")
_SMPLX_KEYS = ("v_template", "f", "shapedirs", "posedirs", "J_regressor", "kintree_table",
               "weights", "hands_componentsl", "hands_componentsr", "hands_meanl", "hands_meanr",
               "lmk_faces_idx", "lmk_bary_coords")
_ARRAY_KEYS = ("betas", "transl", "global_orient", "body_pose", "left_hand_pose",
               "right_hand_pose", "ob_pose", "ob_trans")


class ModelRequiredError(ValueError):
    """Reading this data needs a (licensed) body or hand model that was not given."""


def intercap_path_ids(path: str | Path) -> tuple[str, str, str]:
    """``.../Res/{sub}/{obj}/{seg}/res.pkl`` -> (subject '01', object id '05', segment 'Seg_0').

    Raises DataFormatError when the folders do not follow that layout."""
    path = Path(path)
    seg, obj, sub = path.parent.name, path.parent.parent.name, path.parent.parent.parent.name
    if not (sub.isdigit() and obj.isdigit()):
        raise DataFormatError(f"{path}: expected <root>/Res/<subject>/<object>/<segment>/res.pkl")
    return f"{int(sub):02d}", f"{int(obj):02d}", seg


def intercap_object_name(path_or_id: str | Path | int) -> str:
    """Object name from a res.pkl path (its ``{obj:02d}`` folder) or from an id 1..10."""
    if isinstance(path_or_id, (int, np.integer)):
        obj_id = int(path_or_id)
    elif isinstance(path_or_id, str) and path_or_id.isdigit():
        obj_id = int(path_or_id)
    else:
        obj_id = int(intercap_path_ids(path_or_id)[1])
    if not 1 <= obj_id <= len(INTERCAP_OBJECTS):
        raise DataFormatError(f"{path_or_id}: InterCap object id must be 1..{len(INTERCAP_OBJECTS)}, got {obj_id}")
    return INTERCAP_OBJECTS[obj_id - 1]


def intercap_object_mesh(path: str | Path, objects_dir: str | Path | None = None) -> Path:
    """The object mesh of a res.pkl: ``{objects_dir}/{obj:02d}.ply``, objects_dir default
    ``<root>/objs`` (``<root>`` holds ``Res/``). Not checked for existence."""
    path = Path(path)
    _, obj, _ = intercap_path_ids(path)
    objects_dir = Path(objects_dir) if objects_dir is not None else path.parents[4] / "objs"
    return objects_dir / f"{obj}.ply"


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


def pca_to_flat_pose(coeffs: np.ndarray, components: np.ndarray, mean: np.ndarray) -> np.ndarray:
    """Hand PCA coefficients (T,k) with components (>=k,45) rows and the hand mean (45,)
    (zeros for ``flat_hand_mean=True`` data) -> the applied 45-D axis-angle pose (T,45),
    i.e. a ``flat_hand_mean=True`` pose."""
    coeffs = np.asarray(coeffs, dtype=np.float64)
    components = np.asarray(components, dtype=np.float64)[: coeffs.shape[-1]]
    return coeffs @ components + np.asarray(mean, dtype=np.float64)


def chain_rotation(local_rotations: np.ndarray, parents: np.ndarray, joint: int) -> np.ndarray:
    """Global rotation of ``joint``: local_rotations (T,J,3,3) (joint 0's = the root's
    orientation), parents (J,) with parents[0] = -1 -> (T,3,3) = R_root ... R_parent R_joint."""
    chain = []
    j = joint
    while j >= 0:
        chain.append(j)
        j = int(parents[j]) if j > 0 else -1
    result = local_rotations[:, chain[-1]]
    for j in reversed(chain[:-1]):
        result = result @ local_rotations[:, j]
    return result


def _smplx_file(model_dir: str | Path, gender: str, source: Path) -> Path:
    """The SMPL-X model file for ``gender``: model_dir itself if a file, else
    ``SMPLX_{GENDER}.npz|.pkl`` in model_dir or model_dir/smplx."""
    model_dir = Path(model_dir)
    if model_dir.is_file():
        return model_dir
    names = [f"SMPLX_{gender.upper()}.{ext}" for ext in ("npz", "pkl")]
    tried = [model_dir / n for n in names] + [model_dir / "smplx" / n for n in names]
    for candidate in tried:
        if candidate.is_file():
            return candidate
    raise ModelRequiredError(
        f"{source}: InterCap needs the SMPL-X model ({gender}); none of "
        f"{', '.join(str(t) for t in tried)} exists. Download SMPL-X from https://smpl-x.is.tue.mpg.de "
        "and pass smplx_model_dir=<folder with SMPLX_MALE/FEMALE/NEUTRAL.npz or .pkl>")


def _plain_smplx_arrays(model_file: Path) -> dict[str, np.ndarray]:
    """The SMPL-X model's numeric arrays, read through the restricted unpickler (chumpy
    evaluated, sparse made dense); non-numeric entries are dropped."""
    raw = load_npz(model_file) if model_file.suffix.lower() == ".npz" else load_pickle(model_file)
    if not isinstance(raw, dict):
        raise ModelRequiredError(f"{model_file}: not an SMPL-X model (a {type(raw).__name__})")
    arrays = {}
    for key, value in raw.items():
        value = evaluate_chumpy(value)
        if scipy.sparse.issparse(value):
            value = value.toarray()
        value = np.asarray(value) if not isinstance(value, np.ndarray) else value
        if value.dtype.kind in "biuf":
            arrays[str(key)] = value
    missing = [k for k in _SMPLX_KEYS if k not in arrays]
    if missing:
        raise ModelRequiredError(f"{model_file}: not an SMPL-X model, missing {', '.join(missing)}")
    return arrays


def _build_smplx(model_file: Path, num_pca_comps: int, num_betas: int, batch_size: int):
    """smplx.SMPLX from ``model_file`` (float64, PCA hands, flat_hand_mean=False), without
    letting smplx unpickle the file: its arrays are re-saved as a plain .npz first."""
    try:
        import smplx  # an optional dependency, needed only for InterCap
    except ImportError:
        raise ModelRequiredError("reading InterCap needs the smplx package: pip install smplx") from None
    arrays = _plain_smplx_arrays(model_file)
    with tempfile.TemporaryDirectory() as tmp:
        plain = Path(tmp) / "SMPLX_PLAIN.npz"
        np.savez(plain, **arrays)
        return smplx.SMPLX(str(plain), ext="npz", use_pca=True, num_pca_comps=num_pca_comps,
                           flat_hand_mean=False, num_betas=num_betas, batch_size=batch_size,
                           dtype=torch.float64, use_face_contour=False)


def _require_models(path: Path, smplx_model_dir: str | Path | None, hand_model: HandModel | None,
                    hand_model_path: str | Path | None) -> None:
    if smplx_model_dir is None:
        raise ModelRequiredError(
            f"{path}: InterCap's hand wrist comes from its SMPL-X body fit, so reading it needs the "
            "SMPL-X model: download it from https://smpl-x.is.tue.mpg.de and pass "
            "smplx_model_dir=<folder with SMPLX_MALE/FEMALE/NEUTRAL.npz or .pkl>")
    if not Path(smplx_model_dir).exists():
        raise ModelRequiredError(
            f"{path}: SMPL-X model folder {smplx_model_dir} not found; pass smplx_model_dir=<folder with "
            "SMPLX_MALE/FEMALE/NEUTRAL.npz or .pkl> (from https://smpl-x.is.tue.mpg.de)")
    if hand_model is None and hand_model_path is None:
        raise ModelRequiredError(
            f"{path}: expressing the SMPL-X wrist as MANO parameters needs the hand model: pass "
            "hand_model=<HandModel> or hand_model_path=<MANO_RIGHT.pkl>")


def _smplx_hand(model, data: dict[str, np.ndarray], side: str, batch_size: int):
    """Pose SMPL-X over all frames in chunks of ``batch_size`` (the last one padded).

    Returns numpy (wrist rotation (T,3,3), hand joints (T,21,3) in our order)."""
    n_frames = data["transl"].shape[0]
    parents = model.parents.cpu().numpy()
    tip_ids = [smplx_vertex_ids()[side[0] + name] for name in _TIP_ORDER]
    start = SMPLX_HAND_START[side]
    rotations, joints = [], []
    for lo in range(0, n_frames, batch_size):
        idx = np.minimum(np.arange(lo, lo + batch_size), n_frames - 1)
        t = {k: torch.as_tensor(v[idx], dtype=torch.float64) for k, v in data.items()}
        zeros3 = torch.zeros(batch_size, 3, dtype=torch.float64)
        with torch.no_grad():
            out = model(betas=t["betas"], global_orient=t["global_orient"], body_pose=t["body_pose"],
                        left_hand_pose=t["left_hand_pose"], right_hand_pose=t["right_hand_pose"],
                        transl=t["transl"], jaw_pose=zeros3, leye_pose=zeros3, reye_pose=zeros3,
                        expression=torch.zeros(batch_size, model.num_expression_coeffs, dtype=torch.float64),
                        return_full_pose=True)
        local = axis_angle_to_matrix(out.full_pose.reshape(batch_size, -1, 3)).numpy()
        keep = slice(0, min(batch_size, n_frames - lo))
        rotations.append(chain_rotation(local, parents, SMPLX_WRIST[side])[keep])
        j = out.joints.numpy()
        hand = np.concatenate([j[:, [SMPLX_WRIST[side]]], j[:, start:start + 15],
                               out.vertices.numpy()[:, tip_ids]], axis=1)
        joints.append(hand[keep])
    return np.concatenate(rotations), np.concatenate(joints)


def smplx_vertex_ids() -> dict[str, int]:
    """smplx's fingertip vertex ids on the SMPL-X mesh ('rthumb', 'lindex', ...)."""
    from smplx.vertex_ids import vertex_ids

    return dict(vertex_ids["smplx"])


def read_intercap_sequence(path: str | Path, smplx_model_dir: str | Path | None = None,
                           side: str = "right", *, hand_model: HandModel | None = None,
                           hand_model_path: str | Path | None = None, gender: str | None = None,
                           objects_dir: str | Path | None = None, batch_size: int = 256
                           ) -> SequenceRecord:
    """Read one InterCap ``res.pkl`` as a ``side`` hand sequence (see the module docstring).

    smplx_model_dir: folder with ``SMPLX_{MALE,FEMALE,NEUTRAL}.npz|.pkl`` (or one model
    file); required -- ModelRequiredError (a ValueError) says how to pass it when None or
    missing. hand_model (for ``side``) or hand_model_path (MANO_RIGHT.pkl): gives the
    wrist joint j0 for ``transl``. gender: default from :data:`SUBJECT_GENDERS`, else
    neutral. objects_dir: default ``<root>/objs``. batch_size: frames posed at once.
    """
    path = Path(path)
    if side not in ("right", "left"):
        raise ValueError(f"side must be 'right' or 'left', got {side!r}")
    _require_models(path, smplx_model_dir, hand_model, hand_model_path)
    subject, obj, segment = intercap_path_ids(path)
    object_name = intercap_object_name(obj)
    data = load_intercap_arrays(path)
    n_frames = data["transl"].shape[0]
    gender = gender or SUBJECT_GENDERS.get(subject, "neutral")
    model_file = _smplx_file(smplx_model_dir, gender, path)
    chunk = max(1, min(batch_size, n_frames))
    body = _build_smplx(model_file, data["left_hand_pose"].shape[1], data["betas"].shape[1], chunk)
    betas = data["betas"][:, : body.num_betas]       # smplx may keep fewer than the file has
    data = {**data, "betas": np.pad(betas, ((0, 0), (0, body.num_betas - betas.shape[1])))}
    wrist_rot, joints = _smplx_hand(body, data, side, chunk)

    components = getattr(body, f"{side}_hand_components").double().numpy()
    mean = getattr(body, f"{side}_hand_mean").double().numpy()
    hand_pose = pca_to_flat_pose(data[f"{side}_hand_pose"], components, mean)

    if hand_model is None or hand_model.side != side:
        if hand_model_path is None:
            raise ModelRequiredError(f"{path}: hand_model is a {hand_model.side} hand; pass a {side} one "
                                     "or hand_model_path=<MANO_RIGHT.pkl>")
        hand_model = load_hand_model(hand_model_path, side=side, dtype=torch.float64)
    if hand_model.num_pca_comps is not None or not hand_model.flat_hand_mean:
        raise ValueError("the hand model must take a 45-D axis-angle pose with flat_hand_mean=True")
    with torch.no_grad():
        zeros = torch.zeros(1, 3, dtype=hand_model.v_template.dtype)
        rest = hand_model(zeros, torch.zeros(1, 45, dtype=zeros.dtype))
    j0 = rest.joints[0, 0].double().numpy()

    record = SequenceRecord(
        name=f"intercap_{subject}_{obj}_{segment}_{side}",
        source="intercap",
        side=side,
        fps=INTERCAP_FPS,
        global_orient=matrix_to_axis_angle(wrist_rot),
        hand_pose=hand_pose,
        transl=joints[:, 0] - j0,
        betas=np.zeros(10),
        hand_template=None,
        object_name=object_name,
        object_mesh=intercap_object_mesh(path, objects_dir),
        object_rotation=axis_angle_to_matrix(data["ob_pose"]),
        object_translation=data["ob_trans"].copy(),
        joints=joints,
        subject=subject,
    )
    return record.validate(path)
