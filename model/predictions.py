"""The method over the caches' segments (the ``predict`` and ``fit_mano`` stages) and the
Parquet files they write.

``predict_split`` runs the networks on every segment of a split with the cube input read
from the cube cache (exactly what the initializer was trained on) and the sphere sensed on
the fly at the initialized joints (:meth:`model.predictor.GearsPredictor.network_joints`).
``fit_split`` fits MANO to each variant's joints (with the object, see
:mod:`model.fit_mano`) and adds the trivial baseline (the mean
training pose at the given wrist, :func:`model.baseline.mean_pose_parameters`).

Files (``gears.schema`` tagged, one row group per (variant, segment), rows in frame order;
all positions in the frames cache's canonical right-hand world, metres):

- predictions ``{split}.parquet``: variant (``full`` | ``init_only``), sequence, frame,
  joints (63); its params metadata records ``hand_sha256``, the hand model the networks
  were trained with (:func:`check_predictions_hand`).
- fits ``{split}.parquet``: variant (``full`` | ``init_only`` | ``baseline``), sequence,
  frame, global_orient (3), hand_pose (45), transl (3), betas (10, the segment's, repeated),
  joints (63, the fitted hand's). Vertices are not stored (2292 x 3 floats a frame would be
  ~27 KB): :func:`fitted_hand` rebuilds them exactly from the parameters.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq
import torch
import trimesh
from tqdm import tqdm

from model.fit_mano import ObjectTrack, template_betas
from model.baseline import mean_pose_parameters
from model.dataset import segment_betas
from model.inference_params import FitParams
from model.model_inputs import ModelSettingsError, check_cube_cache, file_sha256
from model.predictor import GearsPredictor, fit_hand
from model.sensor_inputs import Scene
from pipeline.data.feature_cache import (CacheError, check_schema, column_array, fixed_list, read_object_samples,
                                         read_row_group, read_sequences, write_row_groups)
from pipeline.data.mesh_file import read_mesh
from pipeline.geometry.mirror import MIRROR, mirrored_mesh
from pipeline.geometry.object_frame import wrist_to_world
from pipeline.geometry.sensors import ObjectPoints, points_in_frame
from pipeline.hand.layer import HandModel
from pipeline.parallel import ParallelParams, map_jobs

log = logging.getLogger(__name__)
NETWORK_VARIANTS = ("full", "init_only")
VARIANTS = ("full", "init_only", "baseline")
FRAME_COLS = ["sequence", "traj", "joints_local", "wrist_pos", "wrist_rot", "object_rot", "object_transl",
              "global_orient", "hand_pose", "transl"]


@dataclass
class SegmentData:
    """One cached segment (T frames): scene (canonical world), traj (T,252), joints (T,21,3)
    ground truth in the wrist frame, global_orient (T,3), hand_pose (T,45), transl (T,3) the
    right-hand ground-truth MANO params, cube (T,N,6) + cube_valid (T,) or None."""

    name: str
    scene: Scene
    traj: np.ndarray
    joints_local: np.ndarray
    global_orient: np.ndarray
    hand_pose: np.ndarray
    transl: np.ndarray
    cube: np.ndarray | None
    cube_valid: np.ndarray | None


def read_segment(frames_dir: Path, seq: pd.Series, cube_dir: Path | None = None,
                 samples: tuple[np.ndarray, np.ndarray] | None = None, cube_points: int | None = None) -> SegmentData:
    """A row of ``sequences.parquet`` read from the frames cache, with its cube input rebuilt
    from the cube cache when ``cube_dir`` is given (``samples``: the object's unmirrored
    (points, normals); ``cube_points``: the first n stored points, as the training windows)."""
    file, rg = seq["file"], int(seq["row_group"])
    t = read_row_group(frames_dir / file, rg, FRAME_COLS)
    n = len(t)
    if t.column("sequence")[0].as_py() != seq["sequence"]:
        raise CacheError(f"{frames_dir / file}: row group {rg} is not segment {seq['sequence']}")
    col = {c: column_array(t, c, np.float64) for c in FRAME_COLS[1:]}
    scene = Scene(col["wrist_pos"], col["wrist_rot"].reshape(n, 3, 3), col["object_rot"].reshape(n, 3, 3),
                  col["object_transl"])
    cube = valid = None
    if cube_dir is not None:
        c = read_row_group(cube_dir / file, rg, ["sequence", "cube_idx", "cube_valid"])
        if len(c) != n or c.column("sequence")[0].as_py() != seq["sequence"]:
            raise CacheError(f"{cube_dir / file}: row group {rg} does not match the frames (rerun the cube stage)")
        idx = column_array(c, "cube_idx", np.int64)[:, :cube_points]
        valid = c.column("cube_valid").to_numpy(zero_copy_only=False)
        pts, nrm = (x.astype(np.float32) for x in samples)
        if bool(seq["mirrored"]):
            pts, nrm = pts * MIRROR.astype(np.float32), nrm * MIRROR.astype(np.float32)
        cube = points_in_frame(pts, nrm, np.where(valid[:, None], idx, -1), scene.object_rot, scene.object_transl,
                               scene.wrist_rot, scene.wrist_pos).astype(np.float32)
    return SegmentData(str(seq["sequence"]), scene, col["traj"].astype(np.float32), col["joints_local"].reshape(n, 21, 3),
                       col["global_orient"], col["hand_pose"], col["transl"], cube, valid)


def segment_object_mesh(frames_dir: Path, name: str, mirrored: bool) -> trimesh.Trimesh:
    """The object's mesh in its own frame as the segment sees it (mirrored: x -> -x and the
    face winding flipped, so the normals still point out)."""
    path = Path(frames_dir) / "objects" / f"{name}.ply"
    if not path.is_file():
        raise CacheError(f"{path}: object mesh not found (rerun the frames stage)")
    mesh = read_mesh(path)
    return mirrored_mesh(mesh) if mirrored else mesh


def split_sequences(frames_dir: Path, split: str) -> pd.DataFrame:
    """The segments of ``split`` in name order (empty frame when it has none)."""
    seqs = read_sequences(frames_dir)
    return seqs[seqs["split"] == split].sort_values("sequence").reset_index(drop=True)


def variant_rows(variant: str, name: str, values: dict[str, np.ndarray]) -> pa.Table:
    """One segment's rows of a predictions or fits file: variant, sequence, frame and a flat
    column per array of ``values`` (each (T, ...))."""
    t = len(next(iter(values.values())))
    cols = {"variant": pa.array([variant] * t), "sequence": pa.array([name] * t),
            "frame": pa.array(np.arange(t, dtype=np.int32))}
    cols.update({k: fixed_list(v.reshape(t, -1)) for k, v in values.items()})
    return pa.table(cols)


def predict_split(predictor: GearsPredictor, frames_dir: str | Path, cube_dir: str | Path, split: str,
                  out_path: str | Path, init_name: str = "the initializer", given_shape: bool = False) -> pd.DataFrame:
    """Network joints (full and init_only, world) for every segment of ``split`` written to
    ``out_path``, the initializer fed the first ``predictor.sensors.cube.points`` cached cube
    points (the caches must hold what the initializer ``init_name`` was trained on, see
    :func:`model.model_inputs.check_cube_cache`); returns per-segment rows (sequence,
    object, frames, mpjpe_mm (21 joints) and mpjpe20_mm (the 20 predicted: the wrist is an
    input) per variant: the network joints against the ground truth, wrist frame).
    ``given_shape``: the initializer is given each segment's true shape (its template's
    betas) when it reads one."""
    frames_dir, cube_dir = Path(frames_dir), Path(cube_dir)
    check_cube_cache(frames_dir, cube_dir, predictor.sensors, init_name)
    cube_points = predictor.sensors.cube.points
    seqs = split_sequences(frames_dir, split)
    if seqs.empty:
        raise CacheError(f"{frames_dir}: no segments in split {split!r}")
    samples = read_object_samples(cube_dir / "objects.parquet")
    shapes = segment_betas(predictor.hand, seqs) if given_shape else None   # once per distinct template
    views: dict[tuple[str, bool], ObjectPoints] = {}
    tables, stats = [], []
    for i, seq in tqdm(list(seqs.iterrows()), desc=f"predict {split}", unit="segment"):
        obj_name, mirrored = str(seq["object"]), bool(seq["mirrored"])
        if obj_name not in samples:
            raise CacheError(f"{cube_dir / 'objects.parquet'}: no sample of object {obj_name!r} (rerun the cube stage)")
        if (obj_name, mirrored) not in views:
            base = ObjectPoints(*samples[obj_name])
            views[(obj_name, mirrored)] = base.mirrored() if mirrored else base
        seg = read_segment(frames_dir, seq, cube_dir, samples[obj_name], cube_points)
        joints = predictor.network_joints(views[(obj_name, mirrored)], seg.scene, seg.traj, seg.name,
                                          cube=(seg.cube, seg.cube_valid), betas=None if shapes is None else shapes[i])
        row = {"sequence": seg.name, "object": obj_name, "frames": len(seg.traj)}
        for variant, local in (("full", joints.full), ("init_only", joints.init)):
            tables.append(variant_rows(variant, seg.name, {"joints": wrist_to_world(local, seg.scene.wrist_pos, seg.scene.wrist_rot)}))
            error = np.linalg.norm(local - seg.joints_local, axis=-1)
            row[f"{variant}_mpjpe_mm"] = float(error.mean() * 1e3)
            row[f"{variant}_mpjpe20_mm"] = float(error[:, 1:].mean() * 1e3)
        stats.append(row)
    write_row_groups(Path(out_path), tables, "predictions", {"hand_sha256": predictor.sensors.hand_sha256})
    return pd.DataFrame(stats)


def read_variant_table(path: str | Path, kind: str) -> pd.DataFrame:
    """One row per (variant, sequence) of a predictions or fits file: the arrays of every
    column stacked per segment (T, width), frames in order."""
    path = Path(path)
    check_schema(path, kind)
    table = pq.read_table(path)
    names = [f.name for f in table.schema if f.name not in ("variant", "sequence", "frame")]
    arrays = {n: column_array(table, n, np.float64) for n in names}
    variant = table.column("variant").to_numpy(zero_copy_only=False)
    sequence = table.column("sequence").to_numpy(zero_copy_only=False)
    key = pd.DataFrame({"variant": variant, "sequence": sequence})
    rows = []
    for (v, s), idx in key.groupby(["variant", "sequence"], sort=True).indices.items():
        rows.append({"variant": v, "sequence": s, **{n: a[idx] for n, a in arrays.items()}})
    return pd.DataFrame(rows)


def mean_train_pose(frames_dir: str | Path) -> np.ndarray:
    """The mean ``hand_pose`` (45,) over every train frame of the frames cache (axis-angle, rad)."""
    frames_dir = Path(frames_dir)
    seqs = read_sequences(frames_dir)
    total, count = np.zeros(45), 0
    for file in sorted(seqs.loc[seqs["split"] == "train", "file"].unique()):
        check_schema(frames_dir / file, "frames")
        pose = column_array(pq.read_table(frames_dir / file, columns=["hand_pose"]), "hand_pose", np.float64)
        total += pose.sum(0)
        count += len(pose)
    if count == 0:
        raise CacheError(f"{frames_dir}: no train frames for the mean pose")
    return total / count


def object_groups(seqs: pd.DataFrame) -> list[list[int]]:
    """Row positions of ``seqs`` grouped by (object, mirrored), groups in first-seen order:
    the jobs of the per-segment stages (one object mesh per job)."""
    keys = list(zip(seqs["object"].astype(str), seqs["mirrored"].astype(bool)))
    groups: dict[tuple[str, bool], list[int]] = {}
    for i, key in enumerate(keys):
        groups.setdefault(key, []).append(i)
    return list(groups.values())


def map_segment_groups(job: Callable[[list[int]], list[tuple]], seqs: pd.DataFrame, workers: int, desc: str,
                       threads: int | None = None, parallel: ParallelParams = ParallelParams()) -> list[tuple]:
    """``job`` over the :func:`object_groups` of ``seqs`` (in ``workers`` processes with
    ``threads`` torch threads each, or on Ray: ``parallel``, see :func:`pipeline.parallel.map_jobs`) -> its
    per-segment results, tuples whose first item is the segment's row position, in segment
    order (the same whatever the number of workers). The groups start largest first (frames):
    the last to start is then a small one, so the workers finish together (on the real test
    takes one object holds 40 % of the frames; started last, as the name order had it, it
    kept one worker busy for a third of the stage alone)."""
    groups = object_groups(seqs)
    if "frames" in seqs:
        frames = seqs["frames"].to_numpy()
        groups.sort(key=lambda g: -int(frames[g].sum()))   # stable: equal sizes keep their order
    done = map_jobs(job, groups, workers, desc, "segment", map(len, groups), torch_threads=threads, parallel=parallel)
    return sorted(done, key=lambda r: r[0])


@dataclass(frozen=True)
class _FitJob:
    """What a worker needs to fit a group of segments (picklable for the pools' worker processes)."""

    hand: HandModel
    frames_dir: Path
    predictions_path: Path
    seqs: pd.DataFrame
    mean_pose: np.ndarray | None
    fit_params: FitParams
    variants: tuple[str, ...] = NETWORK_VARIANTS
    given_shape: bool = False

    def __call__(self, rows: list[int]) -> list[tuple[int, list[pa.Table], list[dict]]]:
        preds = read_variant_table(self.predictions_path, "predictions").set_index(["variant", "sequence"])
        dtype = self.hand.v_template.dtype
        first = self.seqs.iloc[rows[0]]
        mesh = segment_object_mesh(self.frames_dir, str(first["object"]), bool(first["mirrored"]))
        out = []
        for i in rows:
            seq = self.seqs.iloc[i]
            seg = read_segment(self.frames_dir, seq)
            n = len(seg.traj)
            track = ObjectTrack.from_mesh(mesh, seg.scene.object_rot, seg.scene.object_transl)
            shape = template_betas(self.hand, seq["hand_template"]) if self.given_shape else None
            tables, stats = [], []
            for variant in self.variants:
                if (variant, seg.name) not in preds.index:
                    raise CacheError(f"{self.predictions_path}: no {variant} prediction for {seg.name} (rerun predict)")
                target = preds.loc[(variant, seg.name), "joints"].reshape(n, 21, 3)
                fit = fit_hand(self.hand, target, self.fit_params, track, shape)
                tables.append(variant_rows(variant, seg.name, {
                    "global_orient": fit.global_orient.numpy(), "hand_pose": fit.hand_pose.numpy(),
                    "transl": fit.transl.numpy(), "betas": np.broadcast_to(fit.betas.numpy(), (n, fit.betas.shape[0])),
                    "joints": fit.joints.numpy()}))
                stats.append({"variant": variant, "sequence": seg.name, "frames": n, "fit_error_mm": fit.joint_error_mm})
            if self.mean_pose is None:
                out.append((i, tables, stats))
                continue
            orient, pose, betas, transl = mean_pose_parameters(self.hand, self.mean_pose, seg.scene.wrist_pos,
                                                               seg.global_orient, shape)
            with torch.no_grad():
                joints = self.hand(*(torch.as_tensor(x, dtype=dtype) for x in (orient, pose, np.tile(betas, (n, 1)),
                                                                                transl))).joints.numpy()
            tables.append(variant_rows("baseline", seg.name, {"global_orient": orient, "hand_pose": pose, "transl": transl,
                                                       "betas": np.broadcast_to(betas, (n, len(betas))), "joints": joints}))
            out.append((i, tables, stats))
        return out


def fit_split(hand: HandModel, frames_dir: str | Path, predictions_path: str | Path, split: str,
              mean_pose: np.ndarray | None, out_path: str | Path, fit_params: FitParams = FitParams(),
              workers: int = 1, parallel: ParallelParams = ParallelParams(),
              variants: tuple[str, ...] = NETWORK_VARIANTS, given_shape: bool = False) -> pd.DataFrame:
    """MANO fits (right ``hand``) of each of ``variants``' joints (GEARS's network variants,
    or a Table 1 method's), kept out of the segment's object by the penetration term
    (``fit_params.penetration``), plus, unless ``mean_pose`` is None, the trivial baseline
    (placed, not fitted), for every segment of ``split`` written to ``out_path``; returns rows
    of the fitted variants (variant, sequence, frames, fit_error_mm). ``workers`` > 1 fits the
    objects' segment groups in that many processes, or on Ray (``parallel``; same file as with one).
    ``given_shape``: every method is given the segment's true shape (its template's betas,
    :func:`model.fit_mano.template_betas`), held fixed in the fit and used by the baseline."""
    frames_dir = Path(frames_dir)
    seqs = split_sequences(frames_dir, split)
    job = _FitJob(hand, frames_dir, Path(predictions_path), seqs, None if mean_pose is None else np.asarray(mean_pose),
                  fit_params, tuple(variants), given_shape)
    done = map_segment_groups(job, seqs, workers, f"fit_mano {split}", fit_params.threads, parallel)
    write_row_groups(Path(out_path), [t for _, tables, _ in done for t in tables], "fits")
    return pd.DataFrame([s for _, _, stats in done for s in stats])


def check_predictions_hand(predictions_path: str | Path, hand_path: str | Path, source: str) -> None:
    """Refuse fitting the predictions with a hand model file (given by ``source``) other
    than the one the networks that made them were trained with."""
    recorded = check_schema(Path(predictions_path), "predictions").get("hand_sha256")
    digest = file_sha256(hand_path)
    if recorded != digest:
        raise ModelSettingsError(f"{source}: {hand_path} has sha256 {digest[:12]}... but {predictions_path} was "
                                 f"predicted by networks trained with a hand model of sha256 "
                                 f"{str(recorded)[:12]}... (rerun predict)")


def fitted_hand(hand: HandModel, row: pd.Series) -> tuple[np.ndarray, np.ndarray]:
    """Vertices (T,V,3) and joints (T,21,3) float64 of one fits row (a :func:`read_variant_table`
    row of a fits file), posed with ``hand``."""
    dtype = hand.v_template.dtype
    with torch.no_grad():
        out = hand(*(torch.as_tensor(row[k], dtype=dtype) for k in ("global_orient", "hand_pose", "betas", "transl")))
    return out.vertices.double().numpy(), out.joints.double().numpy()
