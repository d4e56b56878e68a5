"""The records every dataset reader yields and every generator writes from.

Conventions: metres, radians, world z up. Hand parameters follow MANO with
``flat_hand_mean=True`` (pose 0 = flat hand): ``global_orient`` (axis-angle), 45-D
``hand_pose`` (axis-angle of joints 1..15), ``transl``; a left hand's parameters are for
the left model (the mirrored right model, see ``pipeline.hand.mirror``). Object poses use
the column-vector convention: object vertices at frame t are ``R_t @ v + t_t``
(GRAB's row-vector ``v @ R`` is converted once, in its reader).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from pipeline.errors import UserError


class DataFormatError(UserError, ValueError):
    """A dataset file is malformed: the message names the file and the problem."""


@dataclass
class SequenceRecord:
    """One hand interacting with one object over T frames.

    global_orient (T,3); hand_pose (T,45); transl (T,3); betas (10,) or None when the
    subject's shape is given as ``hand_template`` (V,3) (GRAB's ``vtemp``: the model's
    template with the subject's shape applied); object_rotation (T,3,3);
    object_translation (T,3); contact (T, n_object_vertices) int16 body-part ids
    (0 = none; GRAB ids) or None; joints (T,21,3) when the format stores them (ObMan).
    """

    name: str
    source: str
    side: str
    fps: float
    global_orient: np.ndarray
    hand_pose: np.ndarray
    transl: np.ndarray
    betas: np.ndarray | None
    hand_template: np.ndarray | None
    object_name: str
    object_mesh: Path
    object_rotation: np.ndarray
    object_translation: np.ndarray
    contact: np.ndarray | None = None
    joints: np.ndarray | None = None
    subject: str = ""
    synthetic: bool = False

    @property
    def num_frames(self) -> int:
        return int(self.global_orient.shape[0])

    def validate(self, source_file: str | Path) -> "SequenceRecord":
        """Raise DataFormatError naming ``source_file`` on a wrong shape, NaN or a bad side."""
        t = self.num_frames
        if t == 0:
            raise DataFormatError(f"{source_file}: sequence has no frames")
        if self.side not in ("right", "left"):
            raise DataFormatError(f"{source_file}: side must be 'right' or 'left', got {self.side!r}")
        expected = {"global_orient": (t, 3), "hand_pose": (t, 45), "transl": (t, 3),
                    "object_rotation": (t, 3, 3), "object_translation": (t, 3)}
        if self.betas is not None:
            expected["betas"] = (10,)
        if self.contact is not None:
            expected["contact"] = (t, self.contact.shape[1] if self.contact.ndim == 2 else -1)
        if self.joints is not None:
            expected["joints"] = (t, 21, 3)
        for key, shape in expected.items():
            value = getattr(self, key)
            if value.shape != shape:
                raise DataFormatError(f"{source_file}: {key} has shape {value.shape}, expected {shape}")
            if value.dtype.kind == "f" and not np.isfinite(value).all():
                raise DataFormatError(f"{source_file}: {key} contains NaN or infinite values")
        if self.hand_template is not None:
            if self.hand_template.ndim != 2 or self.hand_template.shape[1] != 3:
                raise DataFormatError(f"{source_file}: hand template has shape {self.hand_template.shape}")
            if not np.isfinite(self.hand_template).all():
                raise DataFormatError(f"{source_file}: hand template contains NaN or infinite values")
        return self


@dataclass
class StaticGrasp:
    """A hand grasping an object at rest, in the object's frame (the object is centred at
    its origin, unrotated). global_orient (3,), hand_pose (45,), betas (10,), transl (3,);
    vertices (V,3) and joints (21,3) of the posed hand; grasp_type e.g. 'power'."""

    object_name: str
    object_mesh: Path
    side: str
    global_orient: np.ndarray
    hand_pose: np.ndarray
    betas: np.ndarray
    transl: np.ndarray
    vertices: np.ndarray
    joints: np.ndarray
    grasp_type: str = ""
    seed: int = 0
