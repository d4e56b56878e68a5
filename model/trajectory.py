"""The input of ``gears predict``: a wrist and an object trajectory (:class:`Trajectory`),
and its npz file (:func:`read_trajectory_file`)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from pipeline.data.records import DataFormatError
from pipeline.data.user_files import checked_array, load_npz
from pipeline.geometry.rotations import axis_angle_to_matrix


class TrajectoryInputError(DataFormatError):
    """A trajectory of the wrong shape, with non-finite values or a bad frame rate."""


@dataclass(frozen=True)
class Trajectory:
    """One input: wrist_pos (T,3) the wrist joint, wrist_orient (T,3) MANO global
    orientation (axis-angle), object_transl (T,3), object_rot (T,3,3), fps > 0, side
    "right" | "left" (the hand's own side; left-hand inputs are in the left hand's world);
    betas (S,) the subject's MANO shape, optional (None: the fit finds one)."""

    wrist_pos: np.ndarray
    wrist_orient: np.ndarray
    object_transl: np.ndarray
    object_rot: np.ndarray
    fps: float
    side: str = "right"
    betas: np.ndarray | None = None

    def __post_init__(self) -> None:
        t = len(self.wrist_pos)
        shapes = {"wrist_pos": (t, 3), "wrist_orient": (t, 3), "object_transl": (t, 3), "object_rot": (t, 3, 3)}
        for name, shape in shapes.items():
            arr = np.asarray(getattr(self, name))
            if arr.shape != shape:
                raise TrajectoryInputError(f"{name} has shape {arr.shape}, expected {shape} (T = {t} frames)")
            if not np.isfinite(arr).all():
                raise TrajectoryInputError(f"{name} contains NaN or infinite values")
        if t < 1:
            raise TrajectoryInputError("the trajectory has no frames")
        if not (np.isfinite(self.fps) and self.fps > 0):
            raise TrajectoryInputError(f"fps must be positive, got {self.fps}")
        if self.side not in ("right", "left"):
            raise TrajectoryInputError(f"side must be 'right' or 'left', got {self.side!r}")
        if self.betas is not None:
            betas = np.asarray(self.betas)
            if betas.ndim != 1 or not 1 <= len(betas) <= 300:
                raise TrajectoryInputError(f"betas has shape {betas.shape}, expected (S,) MANO shape coefficients")
            if not np.isfinite(betas).all():
                raise TrajectoryInputError("betas contains NaN or infinite values")

    @property
    def num_frames(self) -> int:
        return len(self.wrist_pos)


def read_trajectory_file(path: str | Path, side: str = "right") -> Trajectory:
    """The ``gears predict`` input npz: ``wrist_transl`` (T,3) wrist joint, ``wrist_orient``
    (T,3) axis-angle, ``object_transl`` (T,3), ``object_orient`` (T,3) axis-angle, ``fps``
    (scalar), optionally ``betas`` (S,) the subject's MANO shape. Errors name the file."""
    path = Path(path)
    data = load_npz(path)
    wrist = checked_array(data, "wrist_transl", path, (None, 3))
    t = len(wrist)
    arrays = {k: checked_array(data, k, path, (t, 3)) for k in ("wrist_orient", "object_transl", "object_orient")}
    fps = checked_array(data, "fps", path, ())
    betas = checked_array(data, "betas", path, (None,)) if "betas" in data else None
    try:
        return Trajectory(wrist, arrays["wrist_orient"], arrays["object_transl"],
                          axis_angle_to_matrix(arrays["object_orient"]), float(fps), side, betas)
    except TrajectoryInputError as exc:
        raise TrajectoryInputError(f"{path}: {exc}") from None
