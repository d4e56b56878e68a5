"""One InterCap ``res.pkl`` as a hand :class:`SequenceRecord`.

InterCap ships SMPL-X body fits, so the hand's wrist (position and global rotation) comes
from posing SMPL-X: reading a sequence needs the SMPL-X model files (licensed, not
bundled) and says so when they are missing (:class:`ModelRequiredError`).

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

from pathlib import Path

import numpy as np
import torch

from pipeline.data.intercap.layout import (SUBJECT_GENDERS, intercap_object_mesh, intercap_object_name,
                                           intercap_path_ids)
from pipeline.data.intercap.res_arrays import load_intercap_arrays
from pipeline.data.intercap.smplx_hand import (ModelRequiredError, build_smplx, pca_to_flat_pose, smplx_file,
                                               smplx_hand_track)
from pipeline.data.records import SequenceRecord
from pipeline.geometry.rotations import axis_angle_to_matrix, matrix_to_axis_angle
from pipeline.hand.layer import HandModel, load_hand_model

INTERCAP_FPS = 30.0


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
    model_file = smplx_file(smplx_model_dir, gender, path)
    chunk = max(1, min(batch_size, n_frames))
    body = build_smplx(model_file, data["left_hand_pose"].shape[1], data["betas"].shape[1], chunk)
    betas = data["betas"][:, : body.num_betas]       # smplx may keep fewer than the file has
    data = {**data, "betas": np.pad(betas, ((0, 0), (0, body.num_betas - betas.shape[1])))}
    wrist_rot, joints = smplx_hand_track(body, data, side, chunk)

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
