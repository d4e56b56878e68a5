"""A baseline over the caches' splits: its features written per split (stage
``baseline_features``), its joints predicted per held-out split (stage ``predict_baseline``).

Feature files: ``{features_dir}/{split}.parquet`` (:func:`model.baselines.common.write_features`),
one row group per segment in name order. Prediction files: the same layout as GEARS's
``data/predictions/{split}.parquet`` (:mod:`model.predictions`) with the method's name as the
variant, so the same MANO fit and scoring read them.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd
from tqdm import tqdm

from model.baselines import method_module
from model.baselines.common import features_table, feature_settings, segment_scenes, write_features, FeatureFile
from model.model_inputs import file_sha256
from model.predictions import map_segment_groups, split_sequences, variant_rows
from pipeline.data.feature_cache import CacheError, write_row_groups
from pipeline.geometry.object_frame import wrist_to_world
from pipeline.hand.layer import load_hand_model
from pipeline.parallel import ParallelParams


@dataclass(frozen=True)
class _ExtractJob:
    """One object's segments of a split through a method's ``extract`` (picklable)."""

    method: str
    params: object
    hand_path: str
    frames_dir: Path
    cube_dir: Path
    seqs: pd.DataFrame

    def __call__(self, rows: list[int]) -> list[tuple]:
        module = method_module(self.method)
        hand = load_hand_model(self.hand_path)
        out = []
        for i, scene in zip(rows, segment_scenes(self.frames_dir, self.cube_dir, "", self.seqs.iloc[rows])):
            feats = module.extract(scene, hand, self.params)
            bad = [k for k, v in feats.items() if len(v) != scene.num_frames or not np.isfinite(v).all()]
            if bad:
                raise ValueError(f"{self.method}: features {bad} of {scene.name} are not finite (T, ...) arrays")
            out.append((i, features_table(scene.name, feats), {k: list(np.shape(v)[1:]) for k, v in feats.items()}))
        return out


def extract_split(method: str, p, hand_path: str | Path, frames_dir: str | Path, cube_dir: str | Path, split: str,
                  out_path: str | Path, workers: int = 1, parallel: ParallelParams = ParallelParams()) -> int:
    """Features of every segment of ``split`` -> ``out_path``; returns the frames written."""
    frames_dir = Path(frames_dir)
    seqs = split_sequences(frames_dir, split)
    if seqs.empty:
        raise CacheError(f"{frames_dir}: no segments in split {split!r}")
    job = _ExtractJob(method, p, str(hand_path), frames_dir, Path(cube_dir), seqs)
    done = map_segment_groups(job, seqs, workers, f"{method} features {split}", 1, parallel)
    write_features(out_path, method, [t for _, t, _ in done], done[0][2], feature_settings(p))
    return int(seqs["frames"].sum())


def predict_split(method: str, model, p, hand_path: str | Path, frames_dir: str | Path, cube_dir: str | Path,
                  features_dir: str | Path, split: str, out_path: str | Path) -> pd.DataFrame:
    """The method's world joints (T,21,3) of every segment of ``split`` -> ``out_path``
    (variant = ``method``; the hand's sha256 recorded as GEARS's predictions do); returns per
    segment rows (sequence, object, frames, mpjpe_mm: the joints against the ground truth,
    before any MANO fit)."""
    module = method_module(method)
    hand = load_hand_model(hand_path)
    feats = FeatureFile(Path(features_dir) / f"{split}.parquet", method, feature_settings(p))
    tables, stats = [], []
    scenes = list(segment_scenes(frames_dir, cube_dir, split))
    if not scenes:
        raise CacheError(f"{frames_dir}: no segments in split {split!r}")
    for scene in tqdm(scenes, desc=f"{method} predict {split}", unit="segment"):
        joints = np.asarray(module.predict(model, scene, feats.segment(scene.name), hand, p), np.float64)
        if joints.shape != (scene.num_frames, 21, 3) or not np.isfinite(joints).all():
            raise ValueError(f"{method}: predicted joints of {scene.name} are not finite (T,21,3), got {joints.shape}")
        s = scene.data.scene
        truth = wrist_to_world(scene.data.joints_local, s.wrist_pos, s.wrist_rot)
        tables.append(variant_rows(method, scene.name, {"joints": joints}))
        stats.append({"sequence": scene.name, "object": str(scene.seq["object"]), "frames": scene.num_frames,
                      "mpjpe_mm": float(np.linalg.norm(joints - truth, axis=-1).mean() * 1e3)})
    write_row_groups(Path(out_path), tables, "predictions", {"hand_sha256": file_sha256(hand_path)})
    return pd.DataFrame(stats)
