"""Building the frames cache from dataset roots: list records, canonicalize in parallel, write.

A root is a GRAB-layout tree (``grab/s*/*.npz`` + ``tools/``: the user's GRAB, the
synthetic MoCap, or the synthesized ObMan sequences), read through
:func:`pipeline.data.grab.read_grab_sequence`, or an InterCap tree (``Res/`` + ``objs/``),
read through :func:`pipeline.data.intercap.sequence.read_intercap_sequence` (which needs SMPL-X).
Each file is read once per requested hand.
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import logging
import shutil
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from pipeline.atomic import atomic_dir
from pipeline.data.feature_cache import write_frames
from pipeline.data.frames import FrameParams, canonical_segments
from pipeline.data.grab import read_grab_sequence
from pipeline.data.intercap.sequence import read_intercap_sequence
from pipeline.data.mesh_file import read_mesh
from pipeline.data.records import DataFormatError
from pipeline.geometry.object_field import ObjectField
from pipeline.hand.model_file import read_hand_model
from pipeline.parallel import ParallelParams, map_jobs
from pipeline.safe_pickle import UnsafePickleError

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class _Context:
    hand_model_path: str
    params: FrameParams
    skip_bad: bool
    smplx_model_dir: str | None = None


LAYOUTS = {"grab": "grab/s*/*.npz", "intercap": "Res/*/*/*/res.pkl"}


def root_layout(root: str | Path) -> str:
    """'grab' for a GRAB-layout root (``grab/``), 'intercap' for InterCap's (``Res/``)."""
    root = Path(root)
    if (root / "Res").is_dir():
        return "intercap"
    return "grab"


def list_sequence_files(roots: dict[str, str], may_be_empty: tuple[str, ...] = ()) -> list[tuple[Path, str, str]]:
    """(file, origin, layout) of every sequence under each root (root -> origin): GRAB's
    ``grab/s*/*.npz`` or InterCap's ``Res/<sub>/<obj>/<seg>/res.pkl``. A root without any is an
    error, except for the origins ``may_be_empty`` (a logged line)."""
    files = []
    for root, origin in roots.items():
        if not Path(root).is_dir():
            raise FileNotFoundError(f"{root}: no such folder (a frames root)")
        layout = root_layout(root)
        found = sorted(Path(root).glob(LAYOUTS[layout]))
        if not found and origin in may_be_empty:
            log.info("%s: no sequences (origin %s)", root, origin)
        elif not found:
            raise FileNotFoundError(f"{root}: no sequences under {LAYOUTS['grab']} or {LAYOUTS['intercap']}")
        files += [(f, origin, layout) for f in found]
    return files


def _read(ctx: _Context, path: Path, layout: str, side: str):
    if layout == "intercap":
        return read_intercap_sequence(path, ctx.smplx_model_dir, side, hand_model_path=ctx.hand_model_path)
    return read_grab_sequence(path, side)


def _segments_of_file(ctx: _Context, job: tuple[Path, str, str]) -> list:
    path, origin, layout = job
    model_data = read_hand_model(ctx.hand_model_path)
    out, surface = [], None
    sides = _sides_in_file(path, ctx.params.sides) if layout == "grab" else ctx.params.sides
    for side in sides:
        try:
            record = _read(ctx, path, layout, side)
            if surface is None:
                surface = ObjectField(read_mesh(record.object_mesh))
            out += [(dataclasses.replace(seg, origin=origin), str(record.object_mesh))
                    for seg in canonical_segments(record, model_data, surface, ctx.params)]
        except (DataFormatError, UnsafePickleError) as exc:
            if not ctx.skip_bad:
                raise
            log.warning("skipping %s", exc)
    return [out]


def _sides_in_file(path: Path, sides: tuple[str, ...]) -> tuple[str, ...]:
    """The requested hands the file has an entry for (GRAB files have both; sequences
    synthesized from static grasps only the acting one). An unreadable file keeps them all,
    so the reader reports it."""
    try:
        with np.load(path, allow_pickle=False) as data:
            keys = set(data.files)
    except (OSError, ValueError):
        return sides
    present = tuple(s for s in sides if ("rhand" if s == "right" else "lhand") in keys)
    return present or sides


def _mesh_digest(path: Path) -> str:
    """Digest of a mesh's content (vertices and faces as loaded), not of its file's bytes."""
    mesh = read_mesh(path)
    h = hashlib.sha256(np.ascontiguousarray(mesh.vertices, np.float64).tobytes())
    h.update(np.ascontiguousarray(mesh.faces, np.int64).tobytes())
    return h.hexdigest()


def build_frames(roots: dict[str, str], hand_model_path: str | Path, out_dir: str | Path,
                 params: FrameParams, workers: int, skip_bad: bool = False,
                 smplx_model_dir: str | Path | None = None, parallel: ParallelParams = ParallelParams(),
                 train_only: tuple[str, ...] = ()):
    """Canonicalize every sequence under ``roots`` (root -> origin: "mocap" | "obman" | "real") into ``out_dir``
    (see :mod:`pipeline.data.feature_cache`; one job per file, fanned out by ``parallel``); returns the sequences
    table. The segments of an origin in ``train_only`` are kept only where their object is a train object (the
    real captures: training data, never a val or test segment), and such a root may hold no sequence at all."""
    files = list_sequence_files(roots, may_be_empty=train_only)
    ctx = _Context(str(hand_model_path), params, skip_bad, None if smplx_model_dir is None else str(smplx_model_dir))
    results = map_jobs(functools.partial(_segments_of_file, ctx), files, workers, "frames", "file",
                       [1] * len(files), parallel=parallel)
    segments, meshes, digests = [], {}, {}
    dropped = 0
    for per_file in results:
        for seg, mesh in per_file:
            if seg.origin in train_only and seg.split != "train":
                dropped += 1
                continue
            segments.append(seg)
            if mesh not in digests:
                digests[mesh] = _mesh_digest(Path(mesh))
            digest = digests[mesh]
            known = meshes.setdefault(seg.object_name, (mesh, digest))
            if known[1] != digest:
                raise DataFormatError(f"{mesh}: object {seg.object_name!r} has a different mesh than {known[0]}")
    if not segments:
        raise DataFormatError(f"{', '.join(map(str, roots))}: no interaction segments found")
    with atomic_dir(out_dir) as tmp_dir:
        for name, (mesh, _) in sorted(meshes.items()):
            (tmp_dir / "objects").mkdir(exist_ok=True)
            shutil.copyfile(mesh, tmp_dir / "objects" / f"{name}.ply")
        table = write_frames(tmp_dir, segments, {"fps": params.fps, "min_frames": params.min_frames,
                                                 "max_wrist_distance": params.max_wrist_distance})
    log.info("frames: %d segments, %d frames from %d files%s", len(table), int(table["frames"].sum()), len(files),
             f" ({dropped} segments of {'/'.join(train_only)} val/test objects left out)" if dropped else "")
    return table
