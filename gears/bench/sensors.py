"""`gears bench sensors`: cube + sphere extraction speed and cache size, against the
published way of computing the same inputs, in the same run.

Reference (the published preprocessing, re-implemented with trimesh/numpy): per frame,
transform the whole object mesh into the wrist frame, slice it by the cube's six planes,
area-sample ``n_points`` points with face normals; transform a 4000-point cloud (sampled
once per sequence) and ball-query each joint, keeping the first K points within r, mapped
into the joint's frame; stored as float32 arrays (about 200 KB a frame).
Ours: KD-tree queries on the object's dense sample moved into the object frame, indices
stored (``compute``), and the coordinates rebuilt from them as the Dataset does (``+ rebuild``).
"""

from __future__ import annotations

import tempfile
import time
import tracemalloc
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pyarrow as pa
import torch
import trimesh

from pipeline.data.feature_cache import (column_array, read_object_samples, read_row_group, read_sequences,
                                         write_row_groups)
from pipeline.data.frames import sequence_seed
from pipeline.data.mesh_file import read_mesh
from pipeline.data.sensor_cache import joint_frames, sphere_indices, sphere_table
from pipeline.geometry.mirror import MIRROR, mirrored_mesh
from pipeline.geometry.object_frame import wrist_to_world
from pipeline.geometry.sensors import CubeSpec, ObjectPoints, cube_sensor, points_in_frame
from pipeline.hand.layer import load_hand_model


@dataclass
class BenchFrames:
    """The benchmark's frames: per segment its object and arrays (float64)."""

    segments: list[dict]

    @property
    def frames(self) -> int:
        return sum(len(s["wrist_pos"]) for s in self.segments)


def load_bench_frames(frames_dir: Path, max_frames: int, seed: int = 0) -> BenchFrames:
    seqs = read_sequences(frames_dir)
    order = np.random.default_rng(seed).permutation(len(seqs))
    out, total = [], 0
    for i in order:
        seq = seqs.iloc[int(i)]
        t = read_row_group(frames_dir / seq["file"], int(seq["row_group"]))
        n = min(len(t), max_frames - total)
        arrays = {c: column_array(t, c, np.float64)[:n] for c in
                  ("wrist_pos", "wrist_rot", "object_rot", "object_transl", "joints_local")}
        arrays.update(name=str(seq["sequence"]), object=str(seq["object"]), mirrored=bool(seq["mirrored"]))
        out.append(arrays)
        total += n
        if total >= max_frames:
            break
    return BenchFrames(out)


def _shape(seg: dict) -> dict:
    n = len(seg["wrist_pos"])
    return {"wrist_pos": seg["wrist_pos"], "wrist_rot": seg["wrist_rot"].reshape(n, 3, 3),
            "object_rot": seg["object_rot"].reshape(n, 3, 3), "object_transl": seg["object_transl"],
            "joints": seg["joints_local"].reshape(n, 21, 3)}


def reference_frame(mesh: trimesh.Trimesh, cloud: np.ndarray, cloud_normals: np.ndarray, wrist_pos, wrist_rot,
                    object_rot, object_transl, joints_local, joint_rot, spec: CubeSpec, radius: float, k: int,
                    rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """One frame the published way: cube (n_points,6) and sphere (21,k,7) float32 arrays."""
    to_wrist = wrist_rot.T @ object_rot
    verts = (mesh.vertices @ to_wrist.T) + wrist_rot.T @ (object_transl - wrist_pos)
    moved = trimesh.Trimesh(verts, mesh.faces, process=False)
    c, h = np.asarray(spec.center), spec.side / 2
    for axis in range(3):
        for sign in (1.0, -1.0):
            normal = np.zeros(3)
            normal[axis] = -sign                       # keep the side towards the centre
            origin = c.copy()
            origin[axis] += sign * h
            if len(moved.faces):
                moved = trimesh.intersections.slice_mesh_plane(moved, normal, origin)
    cube = np.zeros((spec.n_points, 6), np.float32)
    if len(moved.faces) and moved.area > 0:
        pts, face = trimesh.sample.sample_surface(moved, spec.n_points, seed=int(rng.integers(1 << 31)))
        cube = np.concatenate([pts, moved.face_normals[face]], 1).astype(np.float32)
    world = cloud @ object_rot.T + object_transl
    world_n = cloud_normals @ object_rot.T
    joints_world = joints_local @ wrist_rot.T + wrist_pos
    sphere = np.zeros((21, k, 7), np.float32)
    for j in range(21):
        d = np.linalg.norm(world - joints_world[j], axis=1)
        sel = np.flatnonzero(d < radius)[:k]
        frame = wrist_rot @ joint_rot[j]
        sphere[j, : len(sel), :3] = (world[sel] - joints_world[j]) @ frame
        sphere[j, : len(sel), 3:6] = world_n[sel] @ frame
        sphere[j, : len(sel), 6] = 1.0
    return cube, sphere


def run_sensor_bench(frames_dir: str | Path = "data/frames", cube_dir: str | Path = "data/cube",
                     hand_model: str | Path = "data/hand/open_hand_right.pkl", frames: int = 300,
                     reference_frames: int = 60, side: float = 0.18, n_points: int = 2000, radius: float = 0.025,
                     k: int = 300, sample_points: int = 8192) -> dict:
    """Time both ways on the same frames; returns the figures (also printed by the CLI)."""
    frames_dir, cube_dir = Path(frames_dir), Path(cube_dir)
    hand = load_hand_model(hand_model, dtype=torch.float64)
    with torch.no_grad():
        rest = hand(torch.zeros(1, 3, dtype=torch.float64), torch.zeros(1, 45, dtype=torch.float64)).joints[0].numpy()
    template = rest - rest[0]
    v = hand.v_template.numpy()
    spec = CubeSpec(side, tuple((v.min(0) + v.max(0)) / 2 - rest[0]), n_points, 0.2)
    bench = load_bench_frames(frames_dir, frames)
    samples = read_object_samples(cube_dir / "objects.parquet")
    meshes = {}

    # ours: indices (+ rebuilt coordinates)
    start = time.perf_counter()
    tables, rebuilt = [], 0.0
    for seg in bench.segments:
        a = _shape(seg)
        pts, nrm = samples[seg["object"]]
        obj = ObjectPoints(pts * MIRROR, nrm * MIRROR) if seg["mirrored"] else ObjectPoints(pts, nrm)
        rng = sequence_seed(0, seg["name"])
        cube_idx, valid, _ = cube_sensor(obj, a["wrist_pos"], a["wrist_rot"], a["object_rot"], a["object_transl"], spec, rng)
        rot = joint_frames(a["joints"], template)
        s_idx, counts = sphere_indices(obj, a["joints"], a["wrist_pos"], a["wrist_rot"], a["object_rot"],
                                       a["object_transl"], radius, k, rng)
        n = len(a["wrist_pos"])
        tables.append((sphere_table(pa.array([seg["name"]] * n), pa.array(np.arange(n, dtype=np.int32)), s_idx,
                                    counts, a["joints"], rot, len(obj)), cube_idx, valid, s_idx, rot, a, obj))
    ours_compute = time.perf_counter() - start
    start = time.perf_counter()
    for _, cube_idx, valid, s_idx, rot, a, obj in tables:
        p32, n32 = obj.points.astype(np.float32), obj.normals.astype(np.float32)   # as the Dataset holds them
        points_in_frame(p32, n32, np.where(valid[:, None], cube_idx, -1), a["object_rot"],
                        a["object_transl"], a["wrist_rot"], a["wrist_pos"])
        frame_rot = a["wrist_rot"][:, None] @ rot
        frame_pos = wrist_to_world(a["joints"], a["wrist_pos"], a["wrist_rot"])
        points_in_frame(p32, n32, s_idx, a["object_rot"], a["object_transl"], frame_rot, frame_pos)
    rebuilt = time.perf_counter() - start

    # reference on reference_frames frames spread evenly over the same frames
    picks = set(np.linspace(0, bench.frames - 1, min(reference_frames, bench.frames)).astype(int).tolist())
    done, ref_time, offset = 0, 0.0, 0
    for seg, (_, _, _, _, rot, a, _) in zip(bench.segments, tables):
        frames_here = [f for f in range(len(a["wrist_pos"])) if offset + f in picks]
        offset += len(a["wrist_pos"])
        if not frames_here:
            continue
        if seg["object"] not in meshes:
            meshes[seg["object"]] = read_mesh(frames_dir / "objects" / f"{seg['object']}.ply")
        mesh = meshes[seg["object"]]
        start = time.perf_counter()
        if seg["mirrored"]:
            mesh = mirrored_mesh(mesh)
        cloud, face = trimesh.sample.sample_surface(mesh, 4000, seed=0)   # once per sequence
        cloud_n = mesh.face_normals[face]
        rng = np.random.default_rng(0)
        for f in frames_here:
            reference_frame(mesh, cloud, cloud_n, a["wrist_pos"][f], a["wrist_rot"][f], a["object_rot"][f],
                            a["object_transl"][f], a["joints"][f], rot[f], spec, radius, k, rng)
            done += 1
        ref_time += time.perf_counter() - start

    # cache bytes per frame: the cube files on disk, the sphere rows written here
    cube_files = list(cube_dir.rglob("part-0.parquet"))
    cube_frames = int(read_sequences(frames_dir)["frames"].sum())
    cube_bytes = sum(f.stat().st_size for f in cube_files) / cube_frames
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "sphere.parquet"
        write_row_groups(path, [t[0] for t in tables], "sphere", {"k": k, "radius": radius})
        sphere_bytes = path.stat().st_size / bench.frames
    reference_bytes = (n_points * 6 + 21 * k * 7) * 4
    ours_fps = bench.frames / ours_compute
    ours_full_fps = bench.frames / (ours_compute + rebuilt)
    ref_fps = done / ref_time
    return {"frames": bench.frames, "reference_frames": done,
            "ours_frames_per_s": round(ours_fps, 1), "ours_with_rebuild_frames_per_s": round(ours_full_fps, 1),
            "reference_frames_per_s": round(ref_fps, 2), "speedup": round(ours_fps / ref_fps, 1),
            "speedup_with_rebuild": round(ours_full_fps / ref_fps, 1),
            "cube_bytes_per_frame": round(cube_bytes, 1), "sphere_bytes_per_frame": round(sphere_bytes, 1),
            "cache_bytes_per_frame": round(cube_bytes + sphere_bytes, 1), "reference_bytes_per_frame": reference_bytes,
            "bytes_ratio": round(reference_bytes / (cube_bytes + sphere_bytes), 1)}


def epoch_read_memory(frames_dir: str | Path = "data/frames", cube_dir: str | Path = "data/cube",
                      split: str = "train") -> dict:
    """Peak memory (numpy allocations traced + Arrow's pool) of one pass over the training
    windows, beside the size of what was read."""
    from model.dataset import WindowDataset

    pool = pa.default_memory_pool()
    tracemalloc.start()
    start = time.perf_counter()
    ds = WindowDataset(frames_dir, cube_dir, (split,))
    for i in range(len(ds)):
        ds[i]
    seconds = time.perf_counter() - start
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    frames = int(ds.sequences["frames"].sum())
    return {"windows": len(ds), "seconds": round(seconds, 1), "windows_per_s": round(len(ds) / seconds, 1),
            "peak_traced_mb": round(peak / 2**20, 1), "arrow_pool_peak_mb": round(pool.max_memory() / 2**20, 1),
            "dataset_as_float32_mb": round(frames * (2000 * 6 + 252 + 63) * 4 / 2**20, 1)}
