"""The hand of an SMPL-X body fit: the model file (read through the restricted unpickler), its
posing over a sequence, and the hand's wrist rotation, joints and articulation from it.
Needs the licensed SMPL-X model files and the optional ``smplx`` package."""

from __future__ import annotations

import tempfile
from pathlib import Path

import numpy as np
import scipy.sparse
import torch

from pipeline.errors import UserError
from pipeline.geometry.rotations import axis_angle_to_matrix
from pipeline.safe_pickle import evaluate_chumpy, load_npz, load_pickle

# SMPL-X joint indices: wrists, first finger joint of each hand (15 each, MANO order:
# index, middle, pinky, ring, thumb, base to tip).
SMPLX_WRIST = {"left": 20, "right": 21}
SMPLX_HAND_START = {"left": 25, "right": 40}
_TIP_ORDER = ("thumb", "index", "middle", "ring", "pinky")
_SMPLX_KEYS = ("v_template", "f", "shapedirs", "posedirs", "J_regressor", "kintree_table",
               "weights", "hands_componentsl", "hands_componentsr", "hands_meanl", "hands_meanr",
               "lmk_faces_idx", "lmk_bary_coords")


class ModelRequiredError(UserError, ValueError):
    """Reading this data needs a (licensed) body or hand model that was not given."""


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


def smplx_file(model_dir: str | Path, gender: str, source: Path) -> Path:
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


def build_smplx(model_file: Path, num_pca_comps: int, num_betas: int, batch_size: int):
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


def smplx_hand_track(model, data: dict[str, np.ndarray], side: str, batch_size: int):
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
