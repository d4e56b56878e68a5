"""Computing the sensor caches over the frames cache (see :mod:`pipeline.data.feature_cache`).

``build_cube`` samples each object once (``sample_points`` area-uniform points + normals,
seeded by its name), indexes it with an open3d KD-tree, and runs the cube sensor over every
segment in parallel, one partition file per job. ``sphere_table`` holds the sphere sensor's
rows of one segment at given joints (the ground-truth joints in the benchmark);
``build_sphere`` runs it over every segment at the initialized joints of an ``init_joints``
cache (the model's ``sphere`` stage), with the objects' samples of the cube cache. Each
segment draws from its own generator (``sequence_seed(seed, name)``): the output is the
same for any worker count.
"""

from __future__ import annotations

import dataclasses
import functools
import logging
import zlib
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow as pa
import torch
import trimesh

from pipeline.atomic import atomic_dir
from pipeline.data.feature_cache import (CacheError, check_schema, column_array, fixed_list, index_dtype,
                                         read_init_joints, read_object_samples, read_row_group, read_sequences,
                                         write_object_samples, write_row_groups)
from pipeline.data.frames import sequence_seed
from pipeline.data.mesh_file import read_mesh
from pipeline.data.objects import surface_sample
from pipeline.geometry.object_frame import to_object_frame, wrist_to_world
from pipeline.geometry.sensors import CubeSpec, ObjectPoints, cube_sensor, sphere_sensor
from pipeline.hand.ik import analytic_ik
from pipeline.hand.layer import load_hand_model
from pipeline.parallel import ParallelParams, map_jobs
from pipeline.params import dataclass_params, hand_model_path, section

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class CubeParams:
    side: float = 0.18
    center: tuple[float, float, float] | None = None   # None: the rest hand's bounding-box centre
    n_points: int = 2000
    max_wrist_distance: float = 0.2
    sample_points: int = 8192
    seed: int = 0
    workers: int = 2


def rest_hand_center(v_template: np.ndarray, wrist: np.ndarray) -> tuple[float, float, float]:
    """Centre of the rest-pose hand's bounding box relative to the wrist joint (m): the
    cube's default centre in the wrist frame (at rest the wrist frame is the model frame)."""
    lo, hi = v_template.min(0), v_template.max(0)
    return tuple(float(x) for x in (lo + hi) / 2 - wrist)


def rest_cube_center(hand_path: str | Path) -> tuple[float, float, float]:
    """``sensor.cube.center: null`` resolved (by the cube stage, and to check a model file's
    record): the centre of the rest-pose hand's bounding box relative to its wrist (m), from
    the float64 hand model."""
    hand = load_hand_model(hand_path, dtype=torch.float64)
    with torch.no_grad():
        rest = hand(torch.zeros(1, 3, dtype=torch.float64), torch.zeros(1, 45, dtype=torch.float64))
    return rest_hand_center(hand.v_template.numpy(), rest.joints[0, 0].numpy())


def cube_params(params: dict) -> CubeParams:
    """sensor.cube as CubeParams, the centre resolved (null: the rest hand's box centre)."""
    cfg = dataclass_params(CubeParams, section(section(params, "sensor"), "cube", "params.yaml: sensor"), "sensor.cube")
    if cfg.center is None:
        cfg = dataclasses.replace(cfg, center=rest_cube_center(hand_model_path(params)))
    return cfg


def cache_params(params: CubeParams) -> dict:
    """The params recorded in the cube files: those that change their content (not workers)."""
    return {k: v for k, v in asdict(params).items() if k != "workers"}


def sample_object(mesh: trimesh.Trimesh, name: str, count: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """The object's dense sample: (count,3) points and unit normals, float32 values, seeded by name."""
    if len(mesh.faces) == 0 or mesh.area <= 0:
        raise ValueError(f"object {name!r}: mesh has no surface to sample")
    return surface_sample(mesh, count, zlib.crc32(f"{name}:{seed}".encode()))


def object_samples(frames_dir: Path, names: list[str], count: int, seed: int) -> dict:
    out = {}
    for name in sorted(set(names)):
        path = frames_dir / "objects" / f"{name}.ply"
        if not path.is_file():
            raise FileNotFoundError(f"{path}: object mesh not found (rerun the frames stage)")
        p, n = sample_object(read_mesh(path), name, count, seed)
        out[name] = (p.astype(np.float64), n.astype(np.float64))
    return out


@dataclass(frozen=True)
class _CubeJob:
    frames_file: str
    cube_file: str
    object_name: str


def _cube_partition(frames_dir: str, out_dir: str, params: CubeParams, samples_file: str, job: _CubeJob) -> list:
    seqs = read_sequences(frames_dir)
    seqs = seqs[seqs["file"] == job.frames_file].sort_values("row_group")
    pts, nrm = read_object_samples(samples_file)[job.object_name]
    views = {False: ObjectPoints(pts, nrm)}
    spec = CubeSpec(params.side, tuple(params.center), params.n_points, params.max_wrist_distance)
    dtype = index_dtype(len(pts))
    tables, stats = [], []
    cols = ["sequence", "frame", "wrist_pos", "wrist_rot", "object_rot", "object_transl"]
    for _, seq in seqs.iterrows():
        mirrored = bool(seq["mirrored"])
        if mirrored not in views:
            views[mirrored] = views[False].mirrored()
        t = read_row_group(Path(frames_dir) / job.frames_file, int(seq["row_group"]), cols)
        n = len(t)
        idx, valid, inside = cube_sensor(
            views[mirrored], column_array(t, "wrist_pos", np.float64), column_array(t, "wrist_rot", np.float64).reshape(n, 3, 3),
            column_array(t, "object_rot", np.float64).reshape(n, 3, 3), column_array(t, "object_transl", np.float64),
            spec, sequence_seed(params.seed, str(seq["sequence"])))
        tables.append(pa.table({"sequence": t.column("sequence"), "frame": t.column("frame"),
                                "cube_idx": fixed_list(idx, dtype), "cube_valid": pa.array(valid),
                                "cube_inside": pa.array(inside.astype(np.int32))}))
        stats.append({"sequence": seq["sequence"], "frames": n, "valid": int(valid.sum()),
                      "inside_median": float(np.median(inside))})
    write_row_groups(Path(out_dir) / job.cube_file, tables, "cube", cache_params(params))
    return stats


def build_cube(frames_dir: str | Path, out_dir: str | Path, params: CubeParams,
               parallel: ParallelParams = ParallelParams()) -> pd.DataFrame:
    """Cube-sensor indices for every frame of the frames cache (one job per partition, fanned
    out by ``parallel``, :func:`pipeline.parallel.map_jobs`); returns per-segment stats."""
    frames_dir, out_dir = Path(frames_dir), Path(out_dir)
    seqs = read_sequences(frames_dir)
    for f in seqs["file"].unique():
        check_schema(frames_dir / f, "frames")
    samples = object_samples(frames_dir, seqs["object"].tolist(), params.sample_points, params.seed)
    with atomic_dir(out_dir) as tmp_dir:
        samples_file = tmp_dir / "objects.parquet"
        write_object_samples(samples_file, {k: (p.astype(np.float32), n.astype(np.float32))
                                            for k, (p, n) in samples.items()},
                             {"sample_points": params.sample_points, "seed": params.seed})
        parts = seqs.groupby("file", sort=True).agg(object=("object", "first")).reset_index()
        jobs = [_CubeJob(r.file, r.file, r.object) for r in parts.itertuples()]
        work = functools.partial(_cube_partition, str(frames_dir), str(tmp_dir), params, str(samples_file))
        rows = map_jobs(work, jobs, params.workers, "cube", "segment",
                        [int((seqs["file"] == j.frames_file).sum()) for j in jobs], parallel=parallel)
    return pd.DataFrame(rows).sort_values("sequence", ignore_index=True)


def joint_frames(joints_local: np.ndarray, template_joints: np.ndarray) -> np.ndarray:
    """Template-frame rotations (T,21,3,3) of joints (T,21,3) in the wrist frame, from the
    paper's analytic IK against the flat, zero-shape hand's joints (21,3), wrist at 0."""
    res = analytic_ik(torch.as_tensor(joints_local, dtype=torch.float64),
                      torch.as_tensor(template_joints, dtype=torch.float64))
    return res.global_rotations.numpy()


def sphere_indices(obj: ObjectPoints, joints_local: np.ndarray, wrist_pos: np.ndarray, wrist_rot: np.ndarray,
                   object_rot: np.ndarray, object_transl: np.ndarray, radius: float, k: int,
                   rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Sphere sensor at joints given in the wrist frame (T,21,3): indices (T,21,k), counts (T,21)."""
    world = wrist_to_world(joints_local, wrist_pos, wrist_rot)
    return sphere_sensor(obj, to_object_frame(world, object_rot, object_transl), radius, k, rng)


def sphere_table(sequence: pa.Array, frame: pa.Array, indices: np.ndarray, counts: np.ndarray,
                 joints_local: np.ndarray, rotations: np.ndarray, n_samples: int) -> pa.Table:
    """Compact rows of one segment: only the valid indices are stored (variable length)."""
    t, j, _ = indices.shape
    valid = np.arange(indices.shape[2])[None, None, :] < counts[..., None]
    flat = indices[valid].astype(index_dtype(n_samples))                     # frame-major order
    offsets = np.concatenate([[0], np.cumsum(counts.sum(1))]).astype(np.int32)
    return pa.table({"sequence": sequence, "frame": frame,
                     "sphere_idx": pa.ListArray.from_arrays(pa.array(offsets), pa.array(flat)),
                     "sphere_count": fixed_list(counts, np.uint16),
                     "sensor_joints": fixed_list(joints_local.reshape(t, -1)),
                     "sensor_rot": fixed_list(rotations.reshape(t, -1))})


def unpack_sphere(table: pa.Table, k: int) -> tuple[np.ndarray, np.ndarray]:
    """sphere_idx / sphere_count columns back to indices (T,21,k) int64 (−1 = padding) and counts."""
    counts = column_array(table, "sphere_count", np.int64)
    t, j = counts.shape
    flat = table.column("sphere_idx").combine_chunks().values.to_numpy().astype(np.int64)
    out = np.full((t, j, k), -1, dtype=np.int64)
    slot = np.arange(k)[None, None, :] < counts[..., None]
    out[slot] = flat
    return out, counts


@dataclass(frozen=True)
class SphereParams:
    """radius (m; 0: empty sets, i.e. no sensor features), k points kept per joint, seed,
    workers (processes; the output does not depend on it)."""

    radius: float = 0.025
    k: int = 64
    seed: int = 0
    workers: int = 2


def _sphere_partition(frames_dir: str, init_dir: str, out_dir: str, params: SphereParams, samples_file: str,
                      template: np.ndarray, job: tuple[str, str]) -> list:
    file, object_name = job
    seqs = read_sequences(frames_dir)
    seqs = seqs[seqs["file"] == file].sort_values("row_group")
    pts, nrm = read_object_samples(samples_file)[object_name]
    views = {False: ObjectPoints(pts, nrm)}
    cols = ["sequence", "frame", "wrist_pos", "wrist_rot", "object_rot", "object_transl"]
    tables, stats = [], []
    for _, seq in seqs.iterrows():
        mirrored = bool(seq["mirrored"])
        if mirrored not in views:
            views[mirrored] = views[False].mirrored()
        rg = int(seq["row_group"])
        t = read_row_group(Path(frames_dir) / file, rg, cols)
        init, joints = read_init_joints(Path(init_dir) / file, rg)
        if len(init) != len(t) or init.column("sequence")[0].as_py() != seq["sequence"]:
            raise CacheError(f"{Path(init_dir) / file}: row group {rg} does not match the frames (rerun init_joints)")
        n = len(t)
        idx, counts = sphere_indices(
            views[mirrored], joints, column_array(t, "wrist_pos", np.float64),
            column_array(t, "wrist_rot", np.float64).reshape(n, 3, 3), column_array(t, "object_rot", np.float64).reshape(n, 3, 3),
            column_array(t, "object_transl", np.float64), params.radius, params.k,
            sequence_seed(params.seed, str(seq["sequence"])))
        tables.append(sphere_table(t.column("sequence"), t.column("frame"), idx, counts, joints,
                                   joint_frames(joints, template), len(pts)))
        stats.append({"sequence": seq["sequence"], "frames": n, "points": int(counts.sum()),
                      "joints_with_points": int((counts > 0).sum())})
    write_row_groups(Path(out_dir) / file, tables, "sphere", sphere_cache_params(params))
    return stats


def sphere_cache_params(params: SphereParams) -> dict:
    """The params recorded in the sphere files (those that change their content)."""
    return {"radius": params.radius, "k": params.k, "seed": params.seed}


def build_sphere(frames_dir: str | Path, cube_dir: str | Path, init_dir: str | Path, out_dir: str | Path,
                 params: SphereParams, template_joints: np.ndarray,
                 parallel: ParallelParams = ParallelParams()) -> pd.DataFrame:
    """Sphere-sensor rows for every frame of the frames cache, at the joints of the
    ``init_joints`` cache ``init_dir``, in the template frames of the analytic IK against
    ``template_joints`` (21,3) (the flat, zero-shape hand's rest joints, wrist at 0: the
    same as the displacement network's). Object samples: ``cube_dir/objects.parquet``
    (mirrored for mirrored segments). One job per partition, fanned out by ``parallel``.
    Returns per-segment stats (frames, points, joints_with_points)."""
    frames_dir, init_dir, out_dir = Path(frames_dir), Path(init_dir), Path(out_dir)
    template = np.asarray(template_joints, dtype=np.float64)
    if template.shape != (21, 3):
        raise ValueError(f"template joints must be (21,3), got {template.shape}")
    if params.radius < 0 or params.k < 0:
        raise ValueError(f"sensor.sphere: radius and k must be >= 0, got {params.radius} and {params.k}")
    seqs = read_sequences(frames_dir)
    samples_file = Path(cube_dir) / "objects.parquet"
    check_schema(samples_file, "object_samples")
    for f in seqs["file"].unique():
        check_schema(frames_dir / f, "frames")
        check_schema(init_dir / f, "init_joints")
    parts = seqs.groupby("file", sort=True).agg(object=("object", "first"), segments=("sequence", "size")).reset_index()
    jobs = [(r.file, r.object) for r in parts.itertuples()]
    work = functools.partial(_sphere_partition, str(frames_dir), str(init_dir), str(out_dir), params,
                             str(samples_file), template)
    rows = map_jobs(work, jobs, params.workers, "sphere", "segment", parts["segments"].tolist(), parallel=parallel)
    return pd.DataFrame(rows).sort_values("sequence", ignore_index=True)
