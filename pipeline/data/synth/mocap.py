"""The synthetic GRAB-format dataset: subjects, a sequence plan, parallel synthesis, files.

Seeded per sequence by its object's name and its take (``SeedSequence(seed, spawn_key=(crc32(name),
take))``), so the output is the same for any worker count, and a sequence does not change when
other objects or more takes of any object are added (raising ``sequences_per_heldout_object``
leaves the training data as it was); files are written atomically with fixed zip timestamps, so the same
params give the same bytes.
"""

from __future__ import annotations

import functools
import logging
import zlib
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np
import pandas as pd
import torch
import trimesh

from pipeline.atomic import atomic_path
from pipeline.data.grab import grab_hand_entry, grab_object_entry, write_npz_deterministic
from pipeline.data.objects import read_index, read_library_object
from pipeline.data.splits import object_split
from pipeline.data.synth.grasps import GraspSettings, GraspSynthesizer
from pipeline.data.synth.sequences import INTENTS, TABLE_TOP, HandPoser, SequenceSettings, generate_sequence
from pipeline.geometry.object_field import ObjectField
from pipeline.hand.layer import HandModel
from pipeline.hand.model_file import read_hand_model
from pipeline.parallel import ParallelParams, map_jobs
from pipeline.params import ParamsError

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class MocapParams:
    seed: int = 0
    sequences_per_train_object: int = 8
    sequences_per_heldout_object: int = 8
    subjects: int = 10
    left_fraction: float = 0.33
    release_fraction: float = 0.5
    workers: int = 2
    objects: tuple[str, ...] | None = None   # None: every library object
    grid_pitch: float = 0.003
    retries: int = 2   # a sequence whose grasp search failed tries again with this many other seeds
    grasp_type_weights: tuple[float, ...] = (1.0, 1.0, 1.0, 1.0)   # odds of power, precision, tripod, lateral
    pinch_free_curl: tuple[float, float] | None = None   # tip pinches: ring / pinky close to this share of their limits

    def __post_init__(self) -> None:
        self.grasp_settings()   # refuses bad odds or curls before any work starts

    def grasp_settings(self) -> GraspSettings:
        """The grasp synthesizer's settings these params ask for."""
        curl = None if self.pinch_free_curl is None else tuple(float(c) for c in self.pinch_free_curl)
        return GraspSettings(type_weights=tuple(self.grasp_type_weights), pinch_free_curl=curl)


@dataclass(frozen=True)
class Subject:
    sbj_id: str
    gender: str
    betas: np.ndarray = field(repr=False)


def make_subjects(n: int, seed: int) -> list[Subject]:
    """n subjects s1..sn, alternating male/female; betas ~ N(0, 0.8^2), female hands smaller."""
    rng = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(10_000,)))
    out = []
    for i in range(n):
        gender = "male" if i % 2 == 0 else "female"
        betas = rng.normal(0.0, 0.8, 10)
        betas[0] += 0.6 if gender == "male" else -0.8
        out.append(Subject(f"s{i + 1}", gender, betas))
    return out


@dataclass(frozen=True)
class SequenceSpec:
    seed_key: tuple[int, int]   # (crc32 of the object name, take): the sequence's random stream
    object_name: str
    subject: int
    intent: str
    take: int
    side: str
    release: bool

    def relative_path(self, subjects: list[Subject]) -> str:
        return f"grab/{subjects[self.subject].sbj_id}/{self.object_name}_{self.intent}_{self.take}.npz"


def plan_sequences(objects: list[str], params: MocapParams) -> list[SequenceSpec]:
    """Which sequences to make: per object, ``sequences_per_*`` takes over subjects/intents.
    Each object's plan is drawn from its own stream (seeded by its name), so take k of an
    object is the same whatever the other objects and counts are."""
    specs = []
    for name in objects:
        name_key = zlib.crc32(name.encode())
        rng = np.random.default_rng(np.random.SeedSequence(params.seed, spawn_key=(20_000, name_key)))
        count = params.sequences_per_train_object if object_split(name) == "train" else params.sequences_per_heldout_object
        for k in range(count):
            specs.append(SequenceSpec((name_key, k + 1), name, int(rng.integers(params.subjects)),
                                      INTENTS[int(rng.integers(len(INTENTS)))], k + 1,
                                      "left" if rng.random() < params.left_fraction else "right",
                                      bool(rng.random() < params.release_fraction)))
    return specs


@dataclass
class _WorkerContext:
    model_data: object
    library: Path
    out_root: Path
    subjects: list
    params: MocapParams


def _run_object(ctx: _WorkerContext, job: tuple[str, list[SequenceSpec]]) -> list[dict]:
    """Synthesize and write every sequence of one object (in a worker process)."""
    torch.set_num_threads(1)
    name, specs = job
    obj = read_library_object(ctx.library, name)
    mesh, points, normals = obj.mesh, obj.points, obj.normals
    fld = ObjectField(mesh, obj.watertight, grid_pitch=ctx.params.grid_pitch)
    mirrored = fld.mirrored()
    right_model = HandModel(ctx.model_data, dtype=torch.float32)
    left_model = HandModel(ctx.model_data, side="left", dtype=torch.float32)
    results = []
    failures = 0
    for spec in specs:
        subject = ctx.subjects[spec.subject]
        # an object that defeated two sequences in a row gets a small budget (fail fast);
        # deterministic, since one object's sequences always run in order in one process
        hard = failures >= 2
        settings = ctx.params.grasp_settings()
        synth = GraspSynthesizer(right_model, subject.betas, replace(settings, attempts=15) if hard else settings)
        right, left = HandPoser(right_model, subject.betas), HandPoser(left_model, subject.betas)
        seq = None
        for retry in range(1 if hard else ctx.params.retries + 1):  # a failed sequence retries with other seeds
            key = spec.seed_key if retry == 0 else (*spec.seed_key, retry)
            rng = np.random.default_rng(np.random.SeedSequence(ctx.params.seed, spawn_key=key))
            seq = generate_sequence(synth, right, left, mesh, fld, mirrored, (points, normals), spec.side,
                                    spec.release, rng, SequenceSettings(tries=1) if hard else SequenceSettings())
            if seq is not None:
                break
        failures = 0 if seq is not None else failures + 1
        info = {"object": name, "split": object_split(name), "side": spec.side, "written": seq is not None,
                "path": spec.relative_path(ctx.subjects)}
        if seq is not None:
            _write_sequence(ctx, spec, subject, seq)
            gf = seq["grasp_frame"]
            closing = seq["min_distance"][: max(1, gf - int(0.45 * gf))]
            info.update(frames=len(seq["min_distance"]), grasp_type=seq["grasp_type"],
                        grasp_min_distance_mm=float(seq["min_distance"][gf] * 1e3),
                        grasp_penetration_mm=float(max(0.0, -seq["min_distance"][gf:gf + 1].min()) * 1e3),
                        approach_min_distance_mm=float(closing.min() * 1e3))
        results.append(info)
    return results


def _write_sequence(ctx: _WorkerContext, spec: SequenceSpec, subject: Subject, seq: dict) -> None:
    model = ctx.model_data
    t = len(seq["object_translation"])
    acting, idle = seq["hand"], seq["idle"]
    right, left = (acting, idle) if spec.side == "right" else (idle, acting)
    comps = model.hands_components
    hands = {key: grab_hand_entry(h["global_orient"], h["fullpose"], h["transl"], comps,
                                  f"tools/subject_meshes/{subject.gender}/{subject.sbj_id}_{key}.ply")
             for key, h in (("rhand", right), ("lhand", left))}
    eye = np.broadcast_to(np.eye(3), (t, 3, 3))
    arrays = {
        "gender": subject.gender, "sbj_id": subject.sbj_id, "obj_name": spec.object_name,
        "motion_intent": spec.intent, "framerate": np.float64(seq["fps"]), "n_frames": np.int64(t),
        "n_comps": np.int64(24), "rhand": hands["rhand"], "lhand": hands["lhand"],
        "object": grab_object_entry(seq["object_rotation"], seq["object_translation"],
                                    f"tools/object_meshes/contact_meshes/{spec.object_name}.ply", "object_mesh"),
        "table": grab_object_entry(eye, np.broadcast_to(np.array([0.0, 0.45, TABLE_TOP]), (t, 3)),
                                   "tools/object_meshes/contact_meshes/table.ply", "table_mesh"),
        "contact": {"object": seq["contact"]},
        "synthetic": True, "grasp_type": seq["grasp_type"],
    }
    write_npz_deterministic(ctx.out_root / spec.relative_path(ctx.subjects), arrays)


def write_tools(out_root: Path, library: Path, objects: list[str], subjects: list[Subject], model_data) -> None:
    """Subject hand templates (both sides) and contact meshes, in GRAB's tools/ layout."""
    right, left = HandModel(model_data, dtype=torch.float64), HandModel(model_data, side="left", dtype=torch.float64)
    for sbj in subjects:
        for key, model in (("rhand", right), ("lhand", left)):
            poser = HandPoser(model, sbj.betas)
            mesh = trimesh.Trimesh(poser.template, model.faces.numpy(), process=False)
            with atomic_path(out_root / f"tools/subject_meshes/{sbj.gender}/{sbj.sbj_id}_{key}.ply") as tmp:
                tmp.write_bytes(trimesh.exchange.ply.export_ply(mesh, encoding="binary"))
    index = read_index(library)
    for name in objects:
        src = library / index[index["name"] == name].iloc[0]["mesh"]
        with atomic_path(out_root / f"tools/object_meshes/contact_meshes/{name}.ply") as tmp:
            tmp.write_bytes(src.read_bytes())
    table = trimesh.creation.box(extents=(1.2, 0.8, 0.04))
    table.apply_translation((0.0, 0.0, -0.02))
    with atomic_path(out_root / "tools/object_meshes/contact_meshes/table.ply") as tmp:
        tmp.write_bytes(trimesh.exchange.ply.export_ply(table, encoding="binary"))


def synthesize_mocap(library: str | Path, hand_model_path: str | Path, out_root: str | Path,
                     params: MocapParams, parallel: ParallelParams = ParallelParams()) -> pd.DataFrame:
    """Write the whole synthetic GRAB-format dataset (one job per object, fanned out by
    ``parallel``); returns one row per planned sequence."""
    library, out_root = Path(library), Path(out_root)
    model_data = read_hand_model(hand_model_path)
    names = list(read_index(library)["name"])
    if params.objects is not None:
        missing = sorted(set(params.objects) - set(names))
        if missing:
            raise ParamsError(f"params.yaml: raw_mocap.objects not in the library {library}: {', '.join(missing)}")
        names = [n for n in names if n in params.objects]
    subjects = make_subjects(params.subjects, params.seed)
    specs = plan_sequences(names, params)
    write_tools(out_root, library, names, subjects, model_data)
    jobs = [(n, [s for s in specs if s.object_name == n]) for n in names]
    jobs.sort(key=lambda j: -len(j[1]))
    ctx = _WorkerContext(model_data, library, out_root, subjects, params)
    rows = map_jobs(functools.partial(_run_object, ctx), jobs, params.workers, "raw_mocap", "seq",
                    (len(j[1]) for j in jobs), parallel=parallel)
    return pd.DataFrame(rows).sort_values("path").reset_index(drop=True)
