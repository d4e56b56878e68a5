"""What ``gears view`` can show: a catalog of clips by object and take, each loaded on demand.

Everything a catalog needs from disk is checked when it is made, so a wrong path or split
is one line and exit status 2 before any server starts.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Callable

from model.clips import Clip, ClipInputError, clip_from_prediction, clip_from_split, split_segments


@dataclass(frozen=True)
class ClipCatalog:
    """takes: object name -> {take label: key}, in display order; load(key) -> the Clip."""

    title: str
    takes: dict[str, dict[str, str]]
    load: Callable[[str], Clip]

    @property
    def objects(self) -> tuple[str, ...]:
        return tuple(self.takes)


def prediction_catalog(out_dir: str | Path, truth: str | Path | None = None) -> ClipCatalog:
    """The one clip of a ``gears predict`` output directory, with the true hand of ``truth``
    when given (read now, so a bad one fails here)."""
    clip = clip_from_prediction(out_dir, truth)
    return ClipCatalog(f"gears predict: {out_dir}", {clip.name: {Path(out_dir).name: ""}}, lambda _key: clip)


def split_catalog(hand: str | Path, frames_dir: str | Path, fits_dir: str | Path, split: str) -> ClipCatalog:
    """The evaluate stage's segments of ``split`` (frames cache + ``fits_dir/{split}.parquet``,
    the MANO-format ``hand`` they were fitted with), by object, then take (record, side)."""
    from model.model_inputs import frames_fps
    from pipeline.hand.model_file import read_hand_model

    frames_dir, fits_path = Path(frames_dir), Path(fits_dir) / f"{split}.parquet"
    segments = split_segments(frames_dir, split)
    if segments.empty:
        raise ClipInputError(f"{frames_dir}: split {split!r} has no segments (the evaluate splits are val and test)")
    if not fits_path.is_file():
        raise ClipInputError(f"{fits_path}: not found (the fit_mano stage writes the fits of val and test)")
    hand_data = read_hand_model(hand)
    fps = frames_fps(frames_dir)
    takes: dict[str, dict[str, str]] = {}
    for row in segments.sort_values(["object", "sequence"]).itertuples():
        takes.setdefault(str(row.object), {})[f"{row.sequence} ({row.frames} frames)"] = str(row.sequence)
    return ClipCatalog(f"{split} split: {frames_dir}", takes,
                       lambda key: clip_from_split(hand_data, frames_dir, fits_path, split, key, fps=fps))
