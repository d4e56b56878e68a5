"""Training windows over the Parquet caches, read lazily.

A window is ``window`` consecutive frames (default 30) of one segment; windows start every
``stride`` frames (default 15), plus one ending at the segment's last frame. Only the
index (segment, row group, start) is held in memory; an item reads its segment's row group
from the frames and cube files (and the sphere file when given), rebuilds the coordinates of
all its frames from the stored indices (:func:`pipeline.geometry.sensors.points_in_frame`),
and keeps the last few segments so built in a per-instance cache. Peak memory is set by the
object samples and the cache size, not by the dataset's size.

An item (T = window, N = cube points, K = sphere points), float32 unless noted:
``traj`` (T,252); ``joints`` (T,21,3) ground truth in the wrist frame; ``cube`` (T,N,6)
points + normals in the wrist frame, zero where ``cube_valid`` (T,) bool is False; with a
sphere cache also ``init_joints`` (T,21,3) (the joints the sensor sat at), ``sphere``
(T,21,K,6) points + normals in each joint's template frame and ``sphere_mask`` (T,21,K) bool;
given the hand model also ``betas`` (S,): the segment's subject shape (its template's).
"""

from __future__ import annotations

from collections import OrderedDict
from pathlib import Path

import numpy as np
import torch
from torch.utils.data import Dataset

from model.fit_mano import template_betas
from pipeline.data.feature_cache import (CacheError, check_schema, column_array, read_object_samples, read_row_group,
                                         read_sequences)
from pipeline.data.sensor_cache import unpack_sphere
from pipeline.geometry.mirror import MIRROR
from pipeline.geometry.object_frame import wrist_to_world
from pipeline.geometry.sensors import points_in_frame

FRAME_COLS = ["traj", "joints_local", "wrist_pos", "wrist_rot", "object_rot", "object_transl"]


def window_starts(frames: int, window: int, stride: int) -> list[int]:
    """Starts of the windows of a segment of ``frames`` frames (none if it is shorter)."""
    if frames < window:
        return []
    starts = list(range(0, frames - window + 1, stride))
    if starts[-1] != frames - window:
        starts.append(frames - window)
    return starts


class WindowDataset(Dataset):
    """Windows of the segments in ``splits``.

    frames_dir, cube_dir: the frames and cube caches; sphere_dir: a sphere cache (optional;
    ``sphere_k`` its K); include_synthetic: keep the synthesized ObMan segments (origin
    ``obman``); cube_points: use only the first n of the stored cube samples (they are in
    random order, so this is a random subset); cache_size: segments kept built per
    instance (least recently used first out; a segment of T frames holds about
    T x (24 cube_points + 1.4 KB) bytes, plus T x 21 x (25 K + 50) with a sphere cache; a
    cache smaller than the segments a training epoch draws from builds each segment again
    for each of its windows);
    objects: keep only the segments of these objects (None: all); with_cube: False leaves
    the cube out of the items (the displacement network does not read it); hand: the hand
    model whose shape space gives each segment's ``betas`` (None: items carry no shape);
    real_repeat: each window of a segment of origin ``real`` (a real capture) is listed this
    many times, so an epoch draws the real windows that much more often (1: once, as every
    other window).

    ``segment_item(i, start, length)`` reads frames of one whole segment (row ``i`` of
    ``sequences``) in the same item layout, for per-segment inference.
    """

    def __init__(self, frames_dir: str | Path, cube_dir: str | Path, splits: tuple[str, ...] = ("train",),
                 window: int = 30, stride: int = 15, include_synthetic: bool = True,
                 cube_points: int | None = None, sphere_dir: str | Path | None = None, sphere_k: int | None = None,
                 cache_size: int = 8, objects: tuple[str, ...] | None = None, with_cube: bool = True,
                 hand=None, real_repeat: int = 1) -> None:
        if real_repeat < 1:
            raise ValueError(f"real_repeat must be >= 1, got {real_repeat}")
        self.frames_dir, self.cube_dir = Path(frames_dir), Path(cube_dir)
        self.sphere_dir = None if sphere_dir is None else Path(sphere_dir)
        self.window, self.cube_points, self.cache_size = window, cube_points, cache_size
        seqs = read_sequences(self.frames_dir)
        keep = seqs["split"].isin(list(splits))
        if not include_synthetic and "origin" in seqs:
            keep &= seqs["origin"] != "obman"
        if objects is not None:
            keep &= seqs["object"].isin(list(objects))
        self.with_cube = with_cube
        self.sequences = seqs[keep].reset_index(drop=True)
        for f in self.sequences["file"].unique():
            check_schema(self.frames_dir / f, "frames")
            cube_params = check_schema(self.cube_dir / f, "cube")
            if self.sphere_dir is not None:
                sphere_params = check_schema(self.sphere_dir / f, "sphere")
        self.n_cube = None if not len(self.sequences) else int(cube_params["n_points"])
        self.sphere_k = None
        if self.sphere_dir is not None and len(self.sequences):
            self.sphere_k = int(sphere_k or sphere_params["k"])
        samples = read_object_samples(self.cube_dir / "objects.parquet")
        self._samples = {k: (p.astype(np.float32), n.astype(np.float32)) for k, (p, n) in samples.items()}
        origins = self.sequences["origin"] if "origin" in self.sequences else [None] * len(self.sequences)
        repeats = [real_repeat if o == "real" else 1 for o in origins]
        self.windows = np.array([(i, s) for i, (n, k) in enumerate(zip(self.sequences["frames"], repeats))
                                 for _ in range(k) for s in window_starts(int(n), window, stride)],
                                dtype=np.int64).reshape(-1, 2)
        self._cache: OrderedDict = OrderedDict()
        self.betas = None if hand is None else segment_betas(hand, self.sequences)

    def __len__(self) -> int:
        return len(self.windows)

    def _segment(self, i: int) -> dict:
        if i in self._cache:
            self._cache.move_to_end(i)
            return self._cache[i]
        seq = self.sequences.iloc[i]
        file, rg = seq["file"], int(seq["row_group"])
        frames = read_row_group(self.frames_dir / file, rg, FRAME_COLS + ["sequence"])
        sensors = {}
        if self.with_cube:
            sensors["cube"] = read_row_group(self.cube_dir / file, rg, ["sequence", "cube_idx", "cube_valid"])
        if self.sphere_dir is not None:
            sensors["sphere"] = read_row_group(self.sphere_dir / file, rg)
        for t in sensors.values():
            if len(t) != len(frames) or t.column("sequence")[0].as_py() != seq["sequence"]:
                raise CacheError(f"{file}: row group {rg} of the sensor cache does not match the frames "
                                 f"(rerun the stages after frames)")
        # the sensor points of all the segment's frames, built once (the windows of an epoch
        # overlap, and every epoch reads them again); the indices are not kept
        n = len(frames)
        data = {name: column_array(frames, name) for name in FRAME_COLS}
        pts, nrm = self._samples[str(seq["object"])]
        if seq["mirrored"]:
            pts, nrm = pts * MIRROR.astype(np.float32), nrm * MIRROR.astype(np.float32)
        wrist_rot, wrist_pos = data["wrist_rot"].reshape(n, 3, 3), data["wrist_pos"]
        obj_rot, obj_t = data["object_rot"].reshape(n, 3, 3), data["object_transl"]
        if self.with_cube:
            cube_idx = column_array(sensors["cube"], "cube_idx", np.int32)[:, : self.cube_points or None]
            data["cube_valid"] = sensors["cube"].column("cube_valid").to_numpy(zero_copy_only=False)
            idx = np.where(data["cube_valid"][:, None], cube_idx, -1)
            data["cube"] = points_in_frame(pts, nrm, idx, obj_rot, obj_t, wrist_rot, wrist_pos).astype(np.float32)
        if self.sphere_dir is not None:
            sphere = sensors["sphere"]
            sidx = unpack_sphere(sphere, self.sphere_k)[0].astype(np.int32)
            sj = data["sensor_joints"] = column_array(sphere, "sensor_joints").reshape(n, 21, 3)
            frame_rot = wrist_rot[:, None] @ column_array(sphere, "sensor_rot").reshape(n, 21, 3, 3)  # (T,21,3,3) world
            frame_pos = wrist_to_world(sj, wrist_pos, wrist_rot)
            data["sphere"] = points_in_frame(pts, nrm, sidx, obj_rot, obj_t, frame_rot, frame_pos).astype(np.float32)
            data["sphere_mask"] = sidx >= 0
        self._cache[i] = data
        while len(self._cache) > self.cache_size:
            self._cache.popitem(last=False)
        return data

    def __getitem__(self, item: int) -> dict[str, torch.Tensor]:
        i, start = (int(v) for v in self.windows[item])
        return self.segment_item(i, start, self.window)

    def segment_item(self, i: int, start: int = 0, length: int | None = None) -> dict[str, torch.Tensor]:
        """Frames ``start .. start+length`` (default: to the end) of segment ``i`` (a row of
        ``sequences``), as an item with T = the number of frames read."""
        d = self._segment(i)
        n = int(self.sequences["frames"].iloc[i])
        length = n - start if length is None else length
        if start < 0 or length <= 0 or start + length > n:
            raise ValueError(f"frames {start}..{start + length} outside segment {self.sequences['sequence'].iloc[i]} "
                             f"of {n} frames")
        sl = slice(start, start + length)
        out = {"traj": torch.from_numpy(d["traj"][sl].copy()),
               "joints": torch.from_numpy(d["joints_local"][sl].reshape(length, 21, 3).copy())}
        if self.with_cube:
            out["cube"] = torch.from_numpy(d["cube"][sl].copy())
            out["cube_valid"] = torch.from_numpy(d["cube_valid"][sl].copy())
        if self.sphere_dir is not None:
            out["init_joints"] = torch.from_numpy(d["sensor_joints"][sl].copy())
            out["sphere"] = torch.from_numpy(d["sphere"][sl].copy())
            out["sphere_mask"] = torch.from_numpy(d["sphere_mask"][sl].copy())
        if self.betas is not None:
            out["betas"] = torch.from_numpy(self.betas[i].copy())
        return out


def segment_betas(hand, sequences) -> np.ndarray:
    """(N,S) float32: the shape of each row of ``sequences`` (a frames index with
    ``hand_template``), its template's beta in ``hand``'s shape space
    (:func:`model.fit_mano.template_betas`), solved once per distinct template."""
    solved: dict[bytes, np.ndarray] = {}
    out = np.zeros((len(sequences), int(hand.shapedirs.shape[-1])), np.float32)
    for i, template in enumerate(sequences["hand_template"]):
        key = np.asarray(template, np.float32).tobytes()
        if key not in solved:
            solved[key] = template_betas(hand, template).astype(np.float32)
        out[i] = solved[key]
    return out
