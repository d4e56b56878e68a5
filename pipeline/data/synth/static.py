"""Synthetic static grasps in ObMan's meta-pkl layout (the input of ``obman_seqs``).

Per library object of the requested splits, ``grasps_per_object`` grasps by random subjects;
about ``left_fraction`` of them left-handed (a right grasp on the mirrored object, mirrored
back). Seeded per grasp, so any worker count gives the same files.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd
import torch

from pipeline.data.obman.meta_writer import write_obman_meta
from pipeline.data.objects import read_index, read_library_object
from pipeline.data.records import StaticGrasp
from pipeline.data.synth.grasps import GraspSynthesizer
from pipeline.data.synth.mocap import make_subjects
from pipeline.geometry.object_field import ObjectField
from pipeline.geometry.rotations import mirror_axis_angle, mirror_points
from pipeline.hand.layer import HandModel
from pipeline.hand.model_file import read_hand_model
from pipeline.parallel import ParallelParams, map_jobs


@dataclass(frozen=True)
class StaticGraspParams:
    seed: int = 0
    grasps_per_object: int = 6
    splits: tuple[str, ...] = ("train",)
    subjects: int = 10
    left_fraction: float = 0.33
    workers: int = 2
    grid_pitch: float = 0.003


def _object_grasps(ctx: dict, job: tuple[int, str]) -> list[dict]:
    torch.set_num_threads(1)
    start_index, name = job
    params: StaticGraspParams = ctx["params"]
    library: Path = ctx["library"]
    obj = read_library_object(library, name)
    mesh_path, points, normals = obj.mesh_path, obj.points, obj.normals
    fld = ObjectField(obj.mesh, obj.watertight, grid_pitch=params.grid_pitch)
    model_data = ctx["model_data"]
    right = HandModel(model_data, dtype=torch.float32)
    left = HandModel(model_data, side="left", dtype=torch.float32)
    rows = []
    for k in range(params.grasps_per_object):
        i = start_index + k
        rng = np.random.default_rng(np.random.SeedSequence(params.seed, spawn_key=(i,)))
        subject = ctx["subjects"][int(rng.integers(len(ctx["subjects"])))]
        side = "left" if rng.random() < params.left_fraction else "right"
        synth = GraspSynthesizer(right, subject.betas)
        if side == "right":
            g = synth.synthesize(fld, points, normals, rng)
        else:
            g = synth.synthesize(fld.mirrored(), mirror_points(points), mirror_points(normals), rng)
        if g is None:
            rows.append({"object": name, "index": i, "written": False})
            continue
        orient, transl, pose = g["global_orient"], g["transl"], g["hand_pose"]
        if side == "left":
            orient, transl = mirror_axis_angle(orient), mirror_points(transl)
            pose = mirror_axis_angle(pose.reshape(15, 3)).reshape(45)
        model = right if side == "right" else left
        dtype = model.v_template.dtype
        with torch.no_grad():
            out = model(torch.as_tensor(orient, dtype=dtype)[None], torch.as_tensor(pose, dtype=dtype)[None],
                        betas=torch.as_tensor(subject.betas, dtype=dtype)[None], transl=torch.as_tensor(transl, dtype=dtype)[None])
        grasp = StaticGrasp(name, mesh_path, side, orient, pose, subject.betas, transl,
                            out.vertices[0].double().numpy(), out.joints[0].double().numpy(), g["grasp_type"], i)
        meta = ctx["out_root"] / obj.split / "meta" / f"{i:08d}.pkl"
        write_obman_meta(meta, grasp, 1.0, rng, obj.split, hand_components=model.hands_components.numpy())
        d = fld.signed_distance(grasp.vertices)  # a left grasp lies on the real object too
        rows.append({"object": name, "index": i, "written": True, "side": side, "grasp_type": g["grasp_type"],
                     "min_distance_mm": float(d.min() * 1e3)})
    return rows


def synthesize_static_grasps(library: str | Path, hand_model_path: str | Path, out_root: str | Path,
                             params: StaticGraspParams, parallel: ParallelParams = ParallelParams()) -> pd.DataFrame:
    """Write ``out_root/{split}/meta/{idx:08d}.pkl`` for every grasp (one job per object, fanned out
    by ``parallel``); one row per grasp."""
    library, out_root = Path(library), Path(out_root)
    index = read_index(library)
    names = [n for n, s in zip(index["name"], index["split"]) if s in params.splits]
    ctx = {"params": params, "library": library, "out_root": out_root,
           "model_data": read_hand_model(hand_model_path), "subjects": make_subjects(params.subjects, params.seed)}
    jobs = [(i * params.grasps_per_object, n) for i, n in enumerate(names)]
    rows = map_jobs(functools.partial(_object_grasps, ctx), jobs, params.workers, "static_grasps", "grasp",
                    [params.grasps_per_object] * len(jobs), parallel=parallel)
    return pd.DataFrame(rows).sort_values("index").reset_index(drop=True)
