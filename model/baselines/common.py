"""What every baseline of the paper's Table 1 (TOCH, ManipNet, GRIP) shares: the segment it
sees, its feature cache and its model file.

A baseline is a module of this package (``model.baselines.<method>``) with

- ``Params``: a frozen dataclass of all its settings (features, network sizes, training),
  read from ``params.yaml`` ``baselines.<method>`` (its defaults equal that section);
- ``FEATURE_FIELDS``: the names of the ``Params`` fields its features depend on (the feature
  cache records them, so a training setting never re-runs feature extraction and a cache of
  other feature settings is refused);
- ``extract(scene, hand, p) -> {name: (T, ...) float32}``: the cached features of one
  segment (the train split's may use the ground truth, for teacher forcing; a held-out
  split's only what inference is given: the wrist trajectory and the object);
- ``train(data, p, run_dir, live_dir) -> (model, history)``: trained on ``data.train``,
  selected on ``data.val`` (the model's ``config`` dict rebuilds it with ``build``);
- ``build(config) -> nn.Module``;
- ``predict(model, scene, features, hand, p) -> (T,21,3)``: the joints (16 MANO + 5 tips) in
  the segment's canonical world, metres -- the same thing ``data/predictions`` holds for GEARS,
  so that the same ``fit_mano`` and ``evaluate`` score it.

Everything is in the frames cache's canonical right-hand world (left hands mirrored), 30 fps.
"""

from __future__ import annotations

import dataclasses
import json
from dataclasses import dataclass
from pathlib import Path
from typing import Iterator

import numpy as np
import pandas as pd
import pyarrow as pa
import torch
import trimesh
from torch import nn

from model.baselines import METHODS, method_module  # noqa: F401  (METHODS: re-exported for the stages)
from model.model_io import torch_bytes
from model.predictions import SegmentData, read_segment, segment_object_mesh, split_sequences
from pipeline.atomic import atomic_write_bytes
from pipeline.data.feature_cache import (CacheError, check_schema, column_array, fixed_list, read_object_samples,
                                         read_row_group, write_row_groups)
from pipeline.errors import UserError
from pipeline.geometry.sensors import ObjectPoints

FEATURE_KIND = "baseline_features"


@dataclass
class SegmentScene:
    """One segment as a baseline sees it: ``seq`` its row of ``sequences.parquet`` (sequence,
    object, mirrored, split, hand_template, ...), ``data`` its frames (scene: wrist_pos (T,3),
    wrist_rot (T,3,3), object_rot (T,3,3), object_transl (T,3); traj (T,252); the ground truth
    joints_local (T,21,3) in the wrist frame and MANO global_orient / hand_pose / transl),
    ``mesh`` the object's mesh in its own frame and ``points`` its dense surface sample with
    normals (ObjectPoints, KD-tree indexed), both mirrored as the segment is."""

    seq: pd.Series
    data: SegmentData
    mesh: trimesh.Trimesh
    points: ObjectPoints

    @property
    def name(self) -> str:
        return str(self.seq["sequence"])

    @property
    def num_frames(self) -> int:
        return len(self.data.traj)


def segment_scenes(frames_dir: str | Path, cube_dir: str | Path, split: str,
                   seqs: pd.DataFrame | None = None) -> Iterator[SegmentScene]:
    """The segments of ``split`` (or the rows ``seqs`` of it) in name order, with their objects
    (mesh from ``frames_dir/objects``, sample from ``cube_dir/objects.parquet``)."""
    frames_dir, cube_dir = Path(frames_dir), Path(cube_dir)
    seqs = split_sequences(frames_dir, split) if seqs is None else seqs
    samples = read_object_samples(cube_dir / "objects.parquet")
    objects: dict[tuple[str, bool], tuple[trimesh.Trimesh, ObjectPoints]] = {}
    for _, seq in seqs.iterrows():
        key = (str(seq["object"]), bool(seq["mirrored"]))
        if key not in objects:
            if key[0] not in samples:
                raise CacheError(f"{cube_dir / 'objects.parquet'}: no sample of object {key[0]!r} (rerun the cube stage)")
            points = ObjectPoints(*samples[key[0]])
            objects[key] = (segment_object_mesh(frames_dir, *key), points.mirrored() if key[1] else points)
        yield SegmentScene(seq, read_segment(frames_dir, seq), *objects[key])


def feature_settings(p) -> dict:
    """The ``Params`` fields a method's features depend on (its ``FEATURE_FIELDS``)."""
    fields = method_module(type(p).__module__.rsplit(".", 1)[-1]).FEATURE_FIELDS
    values = dataclasses.asdict(p)
    return {k: values[k] for k in fields}


def features_table(name: str, features: dict[str, np.ndarray]) -> pa.Table:
    """One segment's features as rows (one per frame): sequence, frame and a flat float32
    column per feature."""
    t = {len(v) for v in features.values()}
    if len(t) != 1:
        raise ValueError(f"{name}: features of different frame counts {sorted(t)}")
    t = t.pop()
    cols = {"sequence": pa.array([name] * t), "frame": pa.array(np.arange(t, dtype=np.int32))}
    cols.update({k: fixed_list(np.asarray(v, np.float32).reshape(t, -1)) for k, v in sorted(features.items())})
    return pa.table(cols)


def write_features(path: str | Path, method: str, tables: list[pa.Table], shapes: dict[str, list[int]],
                   settings: dict) -> None:
    """A split's feature file: one row group per segment (in the given order), the per-frame
    shape of each feature and the feature settings in its metadata."""
    write_row_groups(Path(path), tables, FEATURE_KIND, {"method": method, "shapes": shapes, "settings": settings})


class FeatureFile:
    """A split's feature file read back: ``segment(name)`` -> {feature: (T, *shape) float32}."""

    def __init__(self, path: str | Path, method: str, settings: dict | None = None) -> None:
        self.path = Path(path)
        meta = check_schema(self.path, FEATURE_KIND)
        if meta.get("method") != method:
            raise CacheError(f"{self.path}: features of {meta.get('method')!r}, expected {method!r}")
        if settings is not None and json.loads(json.dumps(settings)) != meta.get("settings"):
            raise CacheError(f"{self.path}: features made with other settings {meta.get('settings')} than "
                             f"params.yaml's {settings} (rerun baseline_features)")
        self.shapes = {k: tuple(v) for k, v in meta["shapes"].items()}
        import pyarrow.parquet as pq
        f = pq.ParquetFile(self.path)
        self._groups = {f.read_row_group(i, columns=["sequence"]).column(0)[0].as_py(): i
                        for i in range(f.num_row_groups)}

    def names(self) -> list[str]:
        return sorted(self._groups)

    def segment(self, name: str) -> dict[str, np.ndarray]:
        if name not in self._groups:
            raise CacheError(f"{self.path}: no features of segment {name} (rerun baseline_features)")
        t = read_row_group(self.path, self._groups[name])
        return {k: column_array(t, k).reshape(len(t), *shape) for k, shape in self.shapes.items()}


@dataclass
class BaselineData:
    """What a baseline trains on: per split, the scenes and their cached features, in name
    order (``load``); ``hand`` the right hand model (float32). ``val`` is empty when the
    frames cache has no val segments (a tiny project): the method then trains without selection."""

    hand: "object"
    train: list[tuple[SegmentScene, dict[str, np.ndarray]]]
    val: list[tuple[SegmentScene, dict[str, np.ndarray]]]

    @staticmethod
    def load(frames_dir: str | Path, cube_dir: str | Path, features_dir: str | Path, method: str, hand,
             settings: dict | None = None) -> "BaselineData":
        def split(name: str):
            if split_sequences(Path(frames_dir), name).empty:   # e.g. no val objects in a tiny project
                return []
            file = FeatureFile(Path(features_dir) / f"{name}.parquet", method, settings)
            return [(s, file.segment(s.name)) for s in segment_scenes(frames_dir, cube_dir, name)]
        return BaselineData(hand, split("train"), split("val"))


class BaselineModelError(UserError, ValueError):
    """A baseline model file that is missing, unreadable or of another method."""


def save_baseline(model: nn.Module, path: str | Path, method: str, settings: dict, history: list[dict]) -> Path:
    """Write a trained baseline atomically: method, its ``config`` (constructor args), weights,
    the params it was trained with and its epoch history; same inputs give the same bytes."""
    record = {"method": method, "config": model.config, "state_dict": model.state_dict(), "settings": settings,
              "history": history}
    atomic_write_bytes(Path(path), torch_bytes(record))
    return Path(path)


def load_baseline(path: str | Path, method: str) -> tuple[nn.Module, dict]:
    """The network saved by :func:`save_baseline` (eval mode) and its record."""
    path = Path(path)
    if not path.is_file():
        raise BaselineModelError(f"{path}: model file not found (run train_baseline@{method})")
    try:
        record = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:
        raise BaselineModelError(f"{path}: unreadable model file ({type(exc).__name__}: {exc})") from None
    if record.get("method") != method:
        raise BaselineModelError(f"{path}: a model of {record.get('method')!r}, expected {method!r}")
    model = method_module(method).build(record["config"])
    model.load_state_dict(record["state_dict"])
    return model.eval(), record
