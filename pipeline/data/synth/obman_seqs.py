"""Sequences from static grasps (the paper's Data Synthesis section), in GRAB's layout.

Per grasp: target = the grasp's pose and global rotation; source pose = the model's mean
pose (``hands_mean``; pose 0 is the flat hand) plus Gaussian noise, source rotation = the
target's perturbed by a random rotation (axis-angle noise, std in degrees); start
translation = target moved back along the palm's normal by (mean per-frame wrist travel of
the training MoCap at 30 fps) x frames. Translation is interpolated linearly, the global
rotation and every joint rotation by SLERP. The object rests at the origin of its own frame
(identity pose, scaled as in the grasp). A sequence whose largest per-frame intersection
volume exceeds ``iv_threshold_cm3`` is dropped. Seeded per grasp (``SeedSequence(seed,
spawn_key=(n,))``): any worker count gives the same files.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd
import torch
import trimesh
from scipy.spatial import cKDTree

from pipeline.atomic import atomic_path
from pipeline.data.grab import (grab_hand_entry, grab_object_entry, hand_part_id, iter_grab, read_grab_sequence,
                                write_npz_deterministic)
from pipeline.data.mesh_file import read_mesh
from pipeline.data.obman.meta_reader import read_obman_meta
from pipeline.data.splits import object_split
from pipeline.evaluation.metrics import ObjectGeometry, hand_object_metrics
from pipeline.geometry.rotations import axis_angle_to_matrix, matrix_to_axis_angle, slerp_axis_angle
from pipeline.hand.layer import HandModel, model_with_template
from pipeline.hand.model_file import read_hand_model
from pipeline.hand.rigid import apply_rigid
from pipeline.parallel import ParallelParams, map_jobs
from pipeline.params import ParamsError

SEQ_FPS = 30.0


@dataclass(frozen=True)
class ObmanSeqParams:
    seed: int = 0
    frames: int = 60
    pose_noise: float = 0.1            # rad, std of the noise added to hands_mean per pose entry
    rotation_noise_deg: float = 15.0   # std (deg) of each axis-angle component of the perturbation
    iv_threshold_cm3: float = 2.0
    iv_pitch: float = 0.005
    workers: int = 2
    source: str = "synthetic"          # synthetic | obman
    root: str = "data/static_grasps"
    shapenet_root: str | None = None   # real ObMan: the ShapeNetCore.v2 folder
    split: str = "train"


def _acting_hands(mocap_root: Path):
    """Records of the acting hand of each sequence when the manifest says which (the other
    hand of a synthetic sequence rests), else of both hands."""
    manifest = mocap_root / "manifest.parquet"
    if manifest.is_file():
        rows = pd.read_parquet(manifest)
        if {"path", "side", "written"} <= set(rows.columns):
            for _, row in rows[rows["written"]].iterrows():
                yield read_grab_sequence(mocap_root / row["path"], row["side"])
            return
    yield from iter_grab(mocap_root)


def mean_wrist_travel(mocap_root: str | Path, model_path: str | Path, fps: float = SEQ_FPS) -> float:
    """Mean per-frame wrist displacement (m) of the training sequences' acting hands
    resampled to ``fps`` (120 fps -> every 4th frame). The wrist is the model's joint 0, which
    with any pose is the shaped template's wrist plus ``transl``."""
    data = read_hand_model(model_path)
    steps = []
    for rec in _acting_hands(Path(mocap_root)):
        if object_split(rec.object_name) != "train":
            continue
        model = model_with_template(data, rec.hand_template, rec.side)
        with torch.no_grad():
            zero = torch.zeros(1, 3, dtype=torch.float64)
            root = model(zero, torch.zeros(1, 45, dtype=torch.float64)).joints[0, 0].numpy()
        step = max(1, int(round(rec.fps / fps)))
        wrist = rec.transl[::step] + root
        steps.append(np.linalg.norm(np.diff(wrist, axis=0), axis=1))
    if not steps:
        raise FileNotFoundError(f"{mocap_root}: no training sequences to measure the wrist travel on")
    return float(np.concatenate(steps).mean())


def palm_normal(joints: np.ndarray, towards: np.ndarray) -> np.ndarray:
    """Unit normal (3,) of the palm plane (wrist, index base, pinky base of joints (21,3)),
    signed to point from the palm toward the point ``towards`` (3,)."""
    n = np.cross(joints[1] - joints[0], joints[7] - joints[0])
    n /= np.linalg.norm(n)
    palm = joints[[0, 1, 4, 7, 10]].mean(0)
    return n if n @ (towards - palm) >= 0 else -n


def interpolate_sequence(source_orient: np.ndarray, target_orient: np.ndarray, source_pose: np.ndarray,
                         target_pose: np.ndarray, start: np.ndarray, end: np.ndarray, frames: int) -> dict:
    """Frames (T,) from source to target: global_orient (T,3) and the 15 joint rotations of
    the 45-D pose by SLERP, transl (T,3) linearly; progress ``t / (T - 1)``."""
    s = np.linspace(0.0, 1.0, frames)
    orient = slerp_axis_angle(np.tile(source_orient, (frames, 1)), np.tile(target_orient, (frames, 1)), s)
    pose = slerp_axis_angle(np.tile(source_pose.reshape(15, 3), (frames, 1, 1)),
                            np.tile(target_pose.reshape(15, 3), (frames, 1, 1)),
                            np.repeat(s[:, None], 15, 1)).reshape(frames, 45)
    transl = start + s[:, None] * (end - start)
    return {"global_orient": orient, "fullpose": pose, "transl": transl}


@dataclass
class _Context:
    model_data: object
    out_root: Path
    params: ObmanSeqParams
    travel: float
    hand_model_path: str


def _sequence_paths(n: int, obj: str, side: str) -> tuple[str, str, str]:
    sbj = f"s{101 + n}"  # one subject per grasp (its own shape); s1..s10 are the MoCap's
    key = "rhand" if side == "right" else "lhand"
    return (f"grab/{sbj}/{obj}_obman_{n}.npz", f"tools/subject_meshes/neutral/{sbj}_{key[0]}hand.ply", sbj)


def _run_grasps(ctx: _Context, files: list[tuple[int, str]]) -> list[dict]:
    torch.set_num_threads(1)
    p = ctx.params
    models = {side: HandModel(ctx.model_data, side=side, dtype=torch.float64) for side in ("right", "left")}
    objects: dict[str, tuple[trimesh.Trimesh, ObjectGeometry]] = {}
    rows = []
    for n, meta in files:
        rng = np.random.default_rng(np.random.SeedSequence(p.seed, spawn_key=(n,)))
        rec, scale = read_obman_meta(meta, p.shapenet_root, hand_model_path=ctx.hand_model_path)
        model = models[rec.side]
        betas = torch.as_tensor(rec.betas, dtype=torch.float64)[None]
        with torch.no_grad():
            root = model(torch.zeros(1, 3, dtype=torch.float64), torch.zeros(1, 45, dtype=torch.float64),
                         betas=betas).joints[0, 0].numpy()
        # into the object's frame: object vertices R (s v) + t  ->  s v
        rot_o, t_o = rec.object_rotation[0], rec.object_translation[0]
        target_orient, target_transl = apply_rigid(rec.global_orient[0], rec.transl[0], root, rot_o.T, -rot_o.T @ t_o)
        key = f"{rec.object_name}@{scale:.6g}"
        if key not in objects:
            mesh = read_mesh(rec.object_mesh)
            mesh = trimesh.Trimesh(np.asarray(mesh.vertices) * scale, mesh.faces, process=False)
            objects[key] = (mesh, ObjectGeometry.from_mesh(mesh))
        mesh, geom = objects[key]
        target_pose = rec.hand_pose[0]
        with torch.no_grad():
            tj = model(torch.as_tensor(target_orient)[None], torch.as_tensor(target_pose)[None], betas=betas,
                       transl=torch.as_tensor(target_transl)[None]).joints[0].numpy()
        normal = palm_normal(tj, mesh.bounds.mean(0))
        source_pose = model.hands_mean.numpy() + rng.normal(0.0, p.pose_noise, 45)
        perturb = axis_angle_to_matrix(rng.normal(0.0, np.deg2rad(p.rotation_noise_deg), 3))
        source_orient = matrix_to_axis_angle(perturb @ axis_angle_to_matrix(target_orient))
        start = target_transl - normal * ctx.travel * p.frames
        seq = interpolate_sequence(source_orient, target_orient, source_pose, target_pose, start, target_transl, p.frames)
        with torch.no_grad():
            out = model(torch.as_tensor(seq["global_orient"]), torch.as_tensor(seq["fullpose"]),
                        betas=betas.expand(p.frames, -1), transl=torch.as_tensor(seq["transl"]))
        verts = out.vertices.numpy()
        res = hand_object_metrics(geom, verts, model.faces.numpy(), contacts=True, iv_pitch=p.iv_pitch)
        max_iv = float(res.iv_cm3.max())
        rel, vtemp_rel, sbj = _sequence_paths(n, rec.object_name, rec.side)
        keep = max_iv <= p.iv_threshold_cm3
        if keep:
            part = model.weights.argmax(1).numpy()
            contact = np.zeros(res.contacts.shape, np.int16)
            for i in np.flatnonzero(res.contacts.any(1)):
                idx = np.flatnonzero(res.contacts[i])
                _, nearest = cKDTree(verts[i]).query(geom.vertices[idx])
                contact[i, idx] = [hand_part_id(rec.side, int(j)) for j in part[nearest]]
            _write(ctx, n, rec, sbj, rel, vtemp_rel, seq, mesh, contact, model, betas)
        rows.append({"object": rec.object_name, "split": object_split(rec.object_name), "side": rec.side,
                     "written": keep, "path": rel, "frames": p.frames, "max_iv_cm3": max_iv,
                     "source_grasp": str(meta)})
    return rows


def _write(ctx: _Context, n, rec, sbj, rel, vtemp_rel, seq, mesh, contact, model, betas) -> None:
    t = ctx.params.frames
    key = "rhand" if rec.side == "right" else "lhand"
    with torch.no_grad():
        template = model(torch.zeros(1, 3, dtype=torch.float64), torch.zeros(1, 45, dtype=torch.float64),
                         betas=betas).vertices[0].numpy()
    with atomic_path(ctx.out_root / vtemp_rel) as tmp:
        tmp.write_bytes(trimesh.exchange.ply.export_ply(trimesh.Trimesh(template, model.faces.numpy(), process=False),
                                                        encoding="binary"))
    mesh_rel = f"tools/object_meshes/contact_meshes/{rec.object_name}.ply"
    if not (ctx.out_root / mesh_rel).exists():
        with atomic_path(ctx.out_root / mesh_rel) as tmp:
            tmp.write_bytes(trimesh.exchange.ply.export_ply(mesh, encoding="binary"))
    eye = np.broadcast_to(np.eye(3), (t, 3, 3))
    arrays = {
        "gender": "neutral", "sbj_id": sbj, "obj_name": rec.object_name, "motion_intent": "obman",
        "framerate": np.float64(SEQ_FPS), "n_frames": np.int64(t), "n_comps": np.int64(24),
        key: grab_hand_entry(seq["global_orient"], seq["fullpose"], seq["transl"],
                             model.hands_components.numpy(), vtemp_rel),
        "object": grab_object_entry(eye, np.zeros((t, 3)), mesh_rel, "object_mesh"),
        "contact": {"object": contact},
        "synthetic": True,
    }
    write_npz_deterministic(ctx.out_root / rel, arrays)


def synthesize_obman_sequences(hand_model_path: str | Path, mocap_root: str | Path, out_root: str | Path,
                               params: ObmanSeqParams, parallel: ParallelParams = ParallelParams()
                               ) -> tuple[pd.DataFrame, float]:
    """Write every kept sequence under ``out_root`` (jobs fanned out by ``parallel``); returns (one
    row per grasp, wrist travel m/frame)."""
    if params.source not in ("synthetic", "obman"):
        raise ParamsError(f"params.yaml: obman_seqs.source must be synthetic or obman, got {params.source!r}")
    meta_dir = Path(params.root) / params.split / "meta"
    files = sorted(meta_dir.glob("*.pkl"))
    if not files:
        raise FileNotFoundError(f"{meta_dir}: no ObMan meta files")
    travel = mean_wrist_travel(mocap_root, hand_model_path)
    ctx = _Context(read_hand_model(hand_model_path), Path(out_root), params, travel, str(hand_model_path))
    indexed = list(enumerate(str(f) for f in files))
    chunk = 6
    jobs = [indexed[i:i + chunk] for i in range(0, len(indexed), chunk)]
    rows = map_jobs(functools.partial(_run_grasps, ctx), jobs, params.workers, "obman_seqs", "seq",
                    (len(j) for j in jobs), parallel=parallel)
    return pd.DataFrame(rows).sort_values("path").reset_index(drop=True), travel
