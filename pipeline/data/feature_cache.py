"""The Parquet layout of the frames and sensor caches (schema-versioned) and its I/O.

Layout (each directory a few Parquet files, partitioned by split and object; within a
file one row group per sequence segment, rows in frame order):

- ``frames/``: ``sequences.parquet`` (one row per segment: name, record, side, mirrored,
  object, split, subject, source, synthetic, origin, start, frames, file, row_group,
  hand_template),
  ``objects/{object}.ply`` (the meshes the segments use, unmirrored), and
  ``split={split}/object={object}/part-0.parquet`` with the per-frame columns of
  :data:`FRAME_COLUMNS` (float32 fixed-size lists) plus ``sequence`` and ``frame``.
- ``cube/``: ``objects.parquet`` (each object's dense surface sample: object, x, y, z, nx,
  ny, nz, float32, object frame) and the same partition files with ``cube_idx`` (indices
  into the sample, uint16 or uint32), ``cube_valid`` and ``cube_inside`` -- one row per
  frame row, same order.
- ``sphere`` caches: ``sphere_idx`` (the per-joint sets concatenated, list of uint16/32),
  ``sphere_count`` (21 counts), ``sensor_joints`` (63: the joints the sensor sat at, wrist
  frame) and ``sensor_rot`` (189: their template-frame rotations, wrist frame).
- ``init_joints/``: the same partition files with ``init_joints`` (63 float32: the Joint
  Initialization Network's 21 joints, wrist frame, metres) -- one row per frame row.

Coordinates are rebuilt from indices on load (:func:`pipeline.geometry.sensors.points_in_frame`):
the cache is exact and about 4 KB a frame for the cube, at most 2 x 21 x K bytes for the sphere.
Every file carries ``gears.schema`` metadata; a reader refuses another version.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Iterable

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq

from pipeline.atomic import atomic_path
from pipeline.errors import UserError

SCHEMA_VERSION = 1
FRAME_COLUMNS = {
    "joints_local": 63, "wrist_pos": 3, "wrist_rot": 9, "object_rot": 9, "object_transl": 3,
    "global_orient": 3, "hand_pose": 45, "transl": 3, "traj": 252,
}


class CacheError(UserError, ValueError):
    """A cache file is missing, of another schema version, or inconsistent (names the file)."""


def partition_path(split: str, obj: str) -> str:
    return f"split={split}/object={obj}/part-0.parquet"


def fixed_list(values: np.ndarray, dtype=np.float32) -> pa.FixedSizeListArray:
    """(R, ...) array -> a fixed-size list column of R rows."""
    flat = np.ascontiguousarray(values, dtype=dtype).reshape(len(values), -1)
    return pa.FixedSizeListArray.from_arrays(pa.array(flat.reshape(-1)), flat.shape[1])


def column_array(table: pa.Table, name: str, dtype=np.float32) -> np.ndarray:
    """A fixed-size list column back to an (R, width) numpy array, without per-row loops."""
    col = table.column(name).combine_chunks()
    width = col.type.list_size
    return col.values.to_numpy(zero_copy_only=False).astype(dtype, copy=False).reshape(len(col), width)


def index_dtype(n_samples: int):
    return np.uint16 if n_samples <= np.iinfo(np.uint16).max + 1 else np.uint32


def write_row_groups(path: Path, tables: Iterable[pa.Table], kind: str, extra: dict | None = None) -> int:
    """Write tables (one row group each) to ``path`` atomically; returns rows written."""
    tables = list(tables)
    if not tables:
        raise ValueError(f"{path}: nothing to write")
    meta = {"gears.schema": f"{kind}/{SCHEMA_VERSION}"}
    if extra:
        meta["gears.params"] = json.dumps(extra, sort_keys=True)
    schema = tables[0].schema.with_metadata(meta)
    rows = 0
    with atomic_path(path) as tmp:
        with pq.ParquetWriter(tmp, schema, compression="zstd") as writer:
            for t in tables:
                writer.write_table(t.replace_schema_metadata(meta), row_group_size=max(len(t), 1))
                rows += len(t)
    return rows


def check_schema(path: Path, kind: str) -> dict:
    """The file's params metadata; CacheError if it is not a ``kind`` file of this version."""
    if not Path(path).is_file():
        raise CacheError(f"{path}: cache file not found (run the stage that writes it)")
    meta = pq.ParquetFile(path).schema_arrow.metadata or {}
    found = meta.get(b"gears.schema", b"").decode()
    if found != f"{kind}/{SCHEMA_VERSION}":
        raise CacheError(f"{path}: schema {found or 'unknown'!r}, expected {kind}/{SCHEMA_VERSION}")
    return json.loads(meta.get(b"gears.params", b"{}").decode())


def segment_table(seg) -> pa.Table:
    """The per-frame rows of one :class:`pipeline.data.frames.Segment`."""
    t = seg.num_frames
    cols = {"sequence": pa.array([seg.name] * t), "frame": pa.array(np.arange(t, dtype=np.int32))}
    values = {"joints_local": seg.joints_local, "wrist_pos": seg.wrist_pos, "wrist_rot": seg.wrist_rot,
              "object_rot": seg.object_rot, "object_transl": seg.object_transl,
              "global_orient": seg.global_orient, "hand_pose": seg.hand_pose, "transl": seg.transl,
              "traj": seg.traj}
    for name, width in FRAME_COLUMNS.items():
        arr = np.asarray(values[name]).reshape(t, -1)
        if arr.shape[1] != width:
            raise ValueError(f"{seg.name}: {name} has width {arr.shape[1]}, expected {width}")
        cols[name] = fixed_list(arr)
    return pa.table(cols)


def segment_row(seg, file: str, row_group: int) -> dict:
    return {"sequence": seg.name, "record": seg.record_name, "side": seg.side, "mirrored": seg.mirrored,
            "object": seg.object_name, "split": seg.split, "subject": seg.subject, "source": seg.source,
            "synthetic": seg.synthetic, "origin": seg.origin, "start": seg.start, "frames": seg.num_frames, "file": file,
            "row_group": row_group,
            "hand_template": np.asarray(seg.hand_template, np.float32).reshape(-1)}


def write_frames(out_dir: str | Path, segments: list, params: dict) -> pd.DataFrame:
    """Write the frames partitions and ``sequences.parquet``; segments in a fixed order."""
    out_dir = Path(out_dir)
    rows = []
    by_part: dict[tuple[str, str], list] = {}
    for seg in sorted(segments, key=lambda s: s.name):
        by_part.setdefault((seg.split, seg.object_name), []).append(seg)
    for (split, obj), segs in sorted(by_part.items()):
        rel = partition_path(split, obj)
        write_row_groups(out_dir / rel, [segment_table(s) for s in segs], "frames", params)
        rows += [segment_row(s, rel, i) for i, s in enumerate(segs)]
    table = pd.DataFrame(rows)
    with atomic_path(out_dir / "sequences.parquet") as tmp:
        table.to_parquet(tmp, index=False)
    return table


def read_sequences(frames_dir: str | Path) -> pd.DataFrame:
    path = Path(frames_dir) / "sequences.parquet"
    if not path.is_file():
        raise CacheError(f"{path}: frames index not found (run the frames stage)")
    return pd.read_parquet(path)


def read_row_group(path: Path, row_group: int, columns: list[str] | None = None) -> pa.Table:
    return pq.ParquetFile(path).read_row_group(row_group, columns=columns)


def write_object_samples(path: Path, samples: dict[str, tuple[np.ndarray, np.ndarray]], params: dict) -> None:
    frames = []
    for name in sorted(samples):
        p, n = samples[name]
        frames.append(pd.DataFrame({"object": name, "x": p[:, 0], "y": p[:, 1], "z": p[:, 2],
                                    "nx": n[:, 0], "ny": n[:, 1], "nz": n[:, 2]}).astype(
            {c: np.float32 for c in ("x", "y", "z", "nx", "ny", "nz")}))
    table = pa.Table.from_pandas(pd.concat(frames, ignore_index=True), preserve_index=False)
    write_row_groups(path, [table], "object_samples", params)


def read_object_samples(path: str | Path) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """object -> (points (N,3), normals (N,3)) float64 (exact values of the stored float32)."""
    path = Path(path)
    check_schema(path, "object_samples")
    df = pd.read_parquet(path)
    out = {}
    for name, g in df.groupby("object", sort=True):
        out[str(name)] = (g[["x", "y", "z"]].to_numpy(np.float64), g[["nx", "ny", "nz"]].to_numpy(np.float64))
    return out


def init_joints_table(sequence: pa.Array, frame: pa.Array, joints: np.ndarray) -> pa.Table:
    """The rows of one segment of an ``init_joints`` file: joints (T,21,3) metres, wrist frame."""
    joints = np.asarray(joints)
    if joints.ndim != 3 or joints.shape[1:] != (21, 3) or len(joints) != len(sequence):
        raise ValueError(f"init joints must be (T,21,3) with T = {len(sequence)} rows, got {joints.shape}")
    return pa.table({"sequence": sequence, "frame": frame, "init_joints": fixed_list(joints.reshape(len(joints), 63))})


def read_init_joints(path: Path, row_group: int) -> tuple[pa.Table, np.ndarray]:
    """One segment of an ``init_joints`` file: its table (sequence, frame) and joints (T,21,3) float64."""
    t = read_row_group(path, row_group, ["sequence", "frame", "init_joints"])
    return t, column_array(t, "init_joints", np.float64).reshape(len(t), 21, 3)
