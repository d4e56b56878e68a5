"""Speed of the metrics: ms per frame for each metric and all four together.

The open hand (or any MANO-format model) in a closing grasp pose approaches a few
library-like objects (sphere, box, cylinder, capsule at a few thousand vertices) over
``frames`` frames: the first half away from the object, the rest touching and pressing
up to 4 mm in, as in a grasping sequence.
"""

from __future__ import annotations

import importlib.util
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import torch
import trimesh

from pipeline.errors import UserError
from pipeline.evaluation import metrics as current_metrics
from pipeline.evaluation.metrics import (ObjectGeometry, contact_iou_pct, contact_maps, evaluate_sequence,
                                         intersection_volume_cm3, mpjpe_mm, penetration_depth_mm)
from pipeline.geometry.object_frame import to_object_frame
from pipeline.geometry.rotations import axis_angle_to_matrix
from pipeline.hand.layer import HandModel
from pipeline.hand.model_file import read_hand_model


def bench_objects() -> dict[str, trimesh.Trimesh]:
    """Library-like test objects (metres, centred), 2-5k vertices each."""
    box = trimesh.creation.box((0.06, 0.08, 0.05))
    for _ in range(4):
        box = box.subdivide()
    return {"sphere": trimesh.creation.icosphere(4, 0.04),
            "box": box,
            "cylinder": trimesh.creation.cylinder(0.03, 0.12, sections=96).subdivide().subdivide(),
            "capsule": trimesh.creation.capsule(0.1, 0.025, count=[48, 48])}


def _approach(model: HandModel, obj: trimesh.Trimesh, frames: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """(vertices (T,V,3), joints (T,21,3)) of the hand's palm moving onto the object's side."""
    rng = np.random.default_rng(seed)
    dtype = model.v_template.dtype
    pose = model.hands_mean.double().numpy() * 0.8 + rng.normal(0, 0.03, 45)
    with torch.no_grad():
        rest = model(torch.zeros(1, 3, dtype=dtype), torch.as_tensor(pose, dtype=dtype)[None])
    v0 = rest.vertices[0].double().numpy()
    # palm (-y side of the open hand at rest) above the object's top (+y); set it down
    palm = v0[np.argsort(v0[:, 1])[:50]].mean(0)
    top = obj.vertices[:, 1].max()
    gap = np.concatenate([np.linspace(0.05, 0.003, frames // 2), np.linspace(0.0, -0.004, frames - frames // 2)])
    shift = np.stack([np.zeros(frames), top - (v0[:, 1].min()) + gap, np.zeros(frames)], 1)
    shift[:, [0, 2]] = -palm[[0, 2]]
    return v0[None] + shift[:, None], rest.joints[0].double().numpy()[None] + shift[:, None]


def _ms(fn, frames: int, repeats: int) -> float:
    fn()
    start = time.perf_counter()
    for _ in range(repeats):
        fn()
    return (time.perf_counter() - start) / repeats / frames * 1e3


def _turned_sequences(model: HandModel, mesh, frames: int):
    """The bench's prediction and ground truth on a turned object: world vertices (T,V,3) m
    of both, their joints (T,21,3), the object's rotations (T,3,3) and zero translations (T,3)."""
    pred_v, pred_j = _approach(model, mesh, frames, seed=0)
    gt_v, gt_j = _approach(model, mesh, frames, seed=1)
    rot = axis_angle_to_matrix(np.tile([0.0, 0.0, 0.3], (frames, 1)))  # a turned object: hands go to its frame
    pred_w = np.einsum("tij,tvj->tvi", rot, pred_v)
    gt_w = np.einsum("tij,tvj->tvi", rot, gt_v)
    return pred_w, gt_w, pred_j, gt_j, rot, np.zeros((frames, 3))


def run_metric_benchmark(model_path: str | Path = "data/hand/open_hand_right.pkl", frames: int = 40,
                         repeats: int = 3, iv_pitch: float = 0.005) -> dict[str, dict[str, float]]:
    """Print and return ms/frame per object for ``mpjpe``, ``pd``, ``contacts`` (one hand's
    contact map), ``ciou`` (both maps + IoU), ``iv`` and ``all`` (evaluate_sequence: all four,
    prediction against ground truth)."""
    torch.set_num_threads(1)
    model = HandModel(read_hand_model(model_path), dtype=torch.float64)
    faces = model.faces.numpy()
    results = {}
    print(f"metric speed, ms per frame ({frames} frames: half approaching, half touching/pressing; IV pitch {iv_pitch * 1e3:g} mm)")
    for name, mesh in bench_objects().items():
        pred_w, gt_w, pred_j, gt_j, rot, zero = _turned_sequences(model, mesh, frames)
        start = time.perf_counter()
        obj = ObjectGeometry.from_mesh(mesh)
        obj.voxel_occupancy(iv_pitch)
        prep = (time.perf_counter() - start) * 1e3
        local = to_object_frame(pred_w, rot, zero)
        row = {
            "mpjpe": _ms(lambda: mpjpe_mm(pred_j, gt_j), frames, repeats),
            "pd": _ms(lambda: penetration_depth_mm(obj, local), frames, repeats),
            "contacts": _ms(lambda: contact_maps(obj, local, faces), frames, repeats),
            "ciou": _ms(lambda: contact_iou_pct(contact_maps(obj, local, faces),
                                                contact_maps(obj, to_object_frame(gt_w, rot, zero), faces)), frames, repeats),
            "iv": _ms(lambda: intersection_volume_cm3(obj, local, faces, iv_pitch), frames, repeats),
            "all": _ms(lambda: evaluate_sequence(pred_w, gt_w, pred_j, gt_j, faces, obj, rot, zero, iv_pitch),
                       frames, repeats),
            "object_setup_ms": prep,
        }
        results[name] = row
        print(f"  {name:9s} ({len(mesh.vertices)} verts): " + "  ".join(
            f"{k} {v:.2f}" for k, v in row.items() if k != "object_setup_ms") + f"   (object setup {prep:.0f} ms, once)")
    mean_all = float(np.mean([r["all"] for r in results.values()]))
    print(f"  all four, mean over objects: {mean_all:.2f} ms/frame")
    return results


class BenchError(UserError, ValueError):
    """A benchmark cannot run as asked (the message says why)."""


PROJECT_ROOT = Path(__file__).resolve().parents[2]


def metrics_at_revision(rev: str, repo: str | Path = PROJECT_ROOT):
    """The metrics module (the file of :mod:`pipeline.evaluation.metrics`, at its path in this
    tree) as of git revision ``rev`` of ``repo``, loaded as a separate module (its own imports
    resolve to the current tree): the previous code path, for timing only."""
    path = Path(current_metrics.__file__).resolve().relative_to(Path(repo).resolve()).as_posix()
    try:
        source = subprocess.run(["git", "-C", str(repo), "show", f"{rev}:{path}"],
                                check=True, capture_output=True, text=True).stdout
    except (OSError, subprocess.CalledProcessError) as exc:
        detail = getattr(exc, "stderr", "") or str(exc)
        raise BenchError(f"--against {rev}: git show {rev}:{path} failed: {' '.join(detail.split())}") from None
    name = "metrics_at_" + "".join(c if c.isalnum() else "_" for c in rev)
    module = importlib.util.module_from_spec(importlib.util.spec_from_loader(name, loader=None))
    sys.modules[name] = module  # dataclasses look their module up there
    try:
        exec(compile(source, f"{rev}:{path}", "exec"), module.__dict__)
    except ImportError as exc:
        del sys.modules[name]
        raise BenchError(f"--against {rev}: {rev}:{path} imports {exc.name or exc}, "
                         "which this tree no longer has") from None
    return module


def compare_with_revision(rev: str, model_path: str | Path = "data/hand/open_hand_right.pkl", frames: int = 40,
                          repeats: int = 3, iv_pitch: float = 0.005) -> dict[str, dict[str, float]]:
    """All four metrics (evaluate_sequence), ms/frame, of the code at ``rev`` and of the
    current code on the bench sequences, interleaved run by run (so both see the same load);
    checks that both give the same per-frame results. Prints and returns old, new, ratio."""
    old = metrics_at_revision(rev)
    torch.set_num_threads(1)
    model = HandModel(read_hand_model(model_path), dtype=torch.float64)
    faces = model.faces.numpy()
    rows = {}
    print(f"all four metrics, ms per frame: {rev} vs this tree (median of {repeats} interleaved runs)")
    for name, mesh in bench_objects().items():
        pred_w, gt_w, pred_j, gt_j, rot, zero = _turned_sequences(model, mesh, frames)
        runs, results = {}, {}
        for tag, mod in (("old", old), ("new", current_metrics)):
            obj = mod.ObjectGeometry.from_mesh(mesh)
            obj.voxel_occupancy(iv_pitch)
            runs[tag] = (lambda m=mod, o=obj: m.evaluate_sequence(pred_w, gt_w, pred_j, gt_j, faces, o, rot, zero, iv_pitch))
            results[tag] = runs[tag]()
        for key in ("pd_mm_per_frame", "iv_cm3_per_frame", "ciou_pct_per_frame", "collides_per_frame"):
            if not np.allclose(results["old"][key], results["new"][key], equal_nan=True):
                raise BenchError(f"{name}: {key} differs between {rev} and this tree")
        times = {"old": [], "new": []}
        for _ in range(repeats):
            for tag in ("old", "new"):
                start = time.perf_counter()
                runs[tag]()
                times[tag].append((time.perf_counter() - start) / frames * 1e3)
        o, n = float(np.median(times["old"])), float(np.median(times["new"]))
        rows[name] = {"old": o, "new": n, "ratio": o / n}
        print(f"  {name:9s} {rev} {o:6.2f}   now {n:6.2f}   ratio {o / n:4.2f}   (same per-frame results)")
    o = float(np.mean([r["old"] for r in rows.values()]))
    n = float(np.mean([r["new"] for r in rows.values()]))
    print(f"  mean over objects: {rev} {o:.2f}   now {n:.2f}   ratio {o / n:.2f}")
    return rows
