"""DVC stage `real_benchmark`: every Table 1 method on the real captures of the held-out objects
-> metrics/real_benchmark.json.

The real takes (data/real_mocap, GRAB layout, stage real_mocap) through the dataset's frames
and cube code (params ``frames``, ``sensor.cube``); GEARS (models/init.pt + models/disp.pt,
the ``predict`` and ``fit_mano`` params), its initializer alone, each of
``real_benchmark.methods`` (models/baselines/<method>.pt), the mean training pose of
data/frames (``baseline``), the real train takes' mean joints (``real_mean``) and the repaired
truth itself (``truth``) fitted and scored as the evaluate stage does
(:mod:`model.real_benchmark`). Per split (``real_benchmark.splits``; val for choices, test
reported): the :func:`model.scoring.summary` of every variant, GEARS's MPJPE over each
reference's as a ratio with its paired bootstrap interval, and the error per joint and per
phase (contact / free frames), with no method given the take's shape; ``with_shape``: the
same with every method given the take's true shape (held fixed in the MANO fit, the mean pose
built with it; an initializer that reads the shape is given it too). The shape-blind part
scores GEARS, its initializer and the mean pose only: the baselines read no shape, so what
the shape changes for them is their fit alone, and fitting them twice was most of the stage's
time (docs/experiments.md, 12-22 "The real-motion stages' time"). ``grasps``: the real takes'
grasps against the synthetic training data's, a distance per statistic
(:mod:`model.grasp_statistics`), drawn in plots/real_benchmark/grasps.png. Work data goes to data/real_benchmark/, replaced whole.
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass
from pathlib import Path

import pandas as pd
import torch

from model.baselines import grip, manipnet, toch  # noqa: F401  (the methods this stage can run)
from model.baselines.common import load_baseline
from model.baselines.settings import method_params
from model.grasp_statistics import collect, compare, comparison_plot, grasp_statistics, sample_segments
from model.inference_params import inference_params
from model.predictions import fit_split, mean_train_pose, predict_split
from model.real_benchmark import (joint_phase_errors, mean_local_joints, placed_predictions, ratio_bootstrap,
                                  truth_fits)
from model.scoring import METRIC_KEYS, score_split, summary
from model.size_benchmark import GEARS, build_caches, predict_methods
from model.trained_predictor import load_predictor
from pipeline.atomic import atomic_dir, atomic_path
from pipeline.data.sensor_cache import cube_params
from pipeline.data.splits import TEST_OBJECTS, VAL_OBJECTS
from pipeline.errors import exit_process
from pipeline.hand.layer import load_hand_model
from pipeline.hand.model_file import read_hand_model
from pipeline.parallel import parallel_params
from pipeline.params import dataclass_params, hand_model_path, section
from stages.frames import frame_params
from stages.stage import run_stage

REAL_DIR = Path("data/real_mocap")
FRAMES_DIR = Path("data/frames")
INIT_MODEL = Path("models/init.pt")
DISP_MODEL = Path("models/disp.pt")
BASELINE_MODELS = Path("models/baselines")
WORK_DIR = Path("data/real_benchmark")
GRASP_PLOT = Path("plots/real_benchmark/grasps.png")
METRICS = Path("metrics/real_benchmark.json")
METHODS = ("toch", "manipnet", "grip")
HELD_OUT = ("val", "test")


@dataclass(frozen=True)
class RealBenchmarkParams:
    """params.yaml ``real_benchmark``: splits scored (of val, test), the Table 1 baselines
    scored beside GEARS, the IV voxel pitch (m), the synthetic training segments (at most) and
    the frame stride of the grasp comparison, processes and torch threads."""

    splits: tuple[str, ...] = HELD_OUT
    methods: tuple[str, ...] = METHODS
    iv_pitch: float = 0.005
    grasp_segments: int = 120
    grasp_stride: int = 3
    workers: int = 2
    threads: int = 1

    def __post_init__(self) -> None:
        bad = sorted(set(self.splits) - set(HELD_OUT)) + sorted(set(self.methods) - set(METHODS))
        if bad or not self.splits:
            raise ValueError(f"real_benchmark.splits must be among {', '.join(HELD_OUT)} and methods among "
                             f"{', '.join(METHODS)}; got {bad or list(self.splits)}")


def conversion_summary(takes: pd.DataFrame) -> dict:
    """Per split of data/real_mocap's manifest and in total: takes, frames and the
    frame-weighted joint residual and PD (mm) of the joint fit and of the repaired hand, the
    contacts kept (%)."""
    out = {}
    for split, rows in [*takes.groupby("split"), ("all", takes)]:
        w = rows["frames"] / rows["frames"].sum()
        out[str(split)] = {"takes": int(len(rows)), "frames": int(rows["frames"].sum()),
                           **{k: round(float((rows[k] * w).sum()), 3) for k in
                              ("residual_fit_mm", "residual_repaired_mm", "pd_fit_mm", "pd_repaired_mm")},
                           "contacts_kept_pct": round(100.0 * float(rows["contacts_kept"].sum())
                                                      / max(int(rows["finger_contacts"].sum()), 1), 1)}
    return out


def _fit_and_score(hand, hand_data, frames_dir: Path, predictions: dict[str, Path], truth: Path, mean_pose,
                   out_dir: Path, split: str, fit, cfg: RealBenchmarkParams, parallel, given_shape: bool) -> dict:
    """Every method's fit (``given_shape``: each held at the segment's true shape, the mean
    pose with it too) into ``out_dir``, scored beside the ``truth`` fits: the split's summary,
    GEARS over each reference, the error per joint and phase."""
    out_dir.mkdir(parents=True, exist_ok=True)
    fits = []
    for variant, path in predictions.items():
        fits.append(out_dir / f"{variant}.parquet")
        gears = variant == GEARS
        fit_split(hand, frames_dir, path, split, mean_pose if gears else None, fits[-1], fit, workers=fit.workers,
                  parallel=parallel, variants=("full", "init_only") if gears else (variant,), given_shape=given_shape)
    fits.append(truth)
    variants = ("full", "init_only", "baseline", *(["real_mean"] if "real_mean" in predictions else []), "truth",
                *(m for m in cfg.methods if m in predictions))
    scores = score_split(hand_data, frames_dir, fits, split, cfg.iv_pitch, variants, workers=cfg.workers,
                         threads=cfg.threads, parallel=parallel)
    with atomic_path(out_dir / "scores.parquet") as tmp:
        scores[["variant", "sequence", "object", "frames", *METRIC_KEYS]].to_parquet(tmp, index=False)
    return {**summary(scores), "full_over": {ref: ratio_bootstrap(scores, "full", ref)
                                             for ref in ("baseline", "init_only", "real_mean") if ref in variants},
            "where": joint_phase_errors(frames_dir, fits, scores, split)}


def run(params: dict, timings: dict) -> dict:
    cfg = dataclass_params(RealBenchmarkParams, section(params, "real_benchmark"), "real_benchmark")
    torch.set_num_threads(cfg.threads)
    parallel = parallel_params(params)
    hand_path = hand_model_path(params)
    predictor = load_predictor(INIT_MODEL, DISP_MODEL, hand_path, params)
    baselines = {m: (load_baseline(BASELINE_MODELS / f"{m}.pt", m)[0], method_params(params, m)) for m in cfg.methods}
    fit = dataclasses.replace(inference_params(params).fit, workers=cfg.workers)
    hand, hand_data = load_hand_model(hand_path), read_hand_model(hand_path)
    mean_pose = mean_train_pose(FRAMES_DIR)
    out: dict = {}
    takes = pd.read_parquet(REAL_DIR / "manifest.parquet")
    if takes.empty:   # no real take of the library's objects (another objects.source): nothing to score
        with atomic_dir(WORK_DIR), atomic_dir(GRASP_PLOT.parent):
            pass
        return {"takes": 0}
    with atomic_dir(WORK_DIR) as work:
        t0 = time.perf_counter()
        table, _ = build_caches(REAL_DIR, hand_path, work, frame_params(params), cube_params(params), cfg.workers,
                                parallel)
        has_train = bool((table["split"] == "train").any())
        real_mean = mean_local_joints(work / "frames", "train") if has_train else None   # no real train takes: no row
        timings["caches"] = round(time.perf_counter() - t0, 1)
        for split in cfg.splits:
            t0 = time.perf_counter()
            part = work / split
            files = predict_methods(predictor, baselines, hand_path, work / "frames", work / "cube", split, part,
                                    str(INIT_MODEL), cfg.workers, parallel)
            if real_mean is not None:
                files["real_mean"] = placed_predictions(work / "frames", split, "real_mean", real_mean,
                                                        part / "predictions" / "real_mean.parquet",
                                                        predictor.sensors.hand_sha256)
            truth = truth_fits(hand, work / "frames", split, part / "truth.parquet")
            out[split] = _fit_and_score(hand, hand_data, work / "frames", {GEARS: files[GEARS]}, truth, mean_pose,
                                        part / "fits", split, fit, cfg, parallel, given_shape=False)
            shaped = dict(files)
            if predictor.init_net.shape_dim:   # GEARS reads the shape too: its networks run again, given it
                shaped[GEARS] = part / "predictions" / "gears_with_shape.parquet"
                predict_split(predictor, work / "frames", work / "cube", split, shaped[GEARS], str(INIT_MODEL),
                              given_shape=True)
            out[split]["with_shape"] = _fit_and_score(hand, hand_data, work / "frames", shaped, truth, mean_pose,
                                                      part / "fits_with_shape", split, fit, cfg, parallel,
                                                      given_shape=True)
            timings[split] = round(time.perf_counter() - t0, 1)
        t0 = time.perf_counter()
        synthetic = sample_segments(FRAMES_DIR, "train", "mocap", cfg.grasp_segments)
        grasps = compare(grasp_statistics(collect(hand_data, FRAMES_DIR, synthetic, cfg.grasp_stride)),
                         grasp_statistics(collect(hand_data, work / "frames", sample_segments(work / "frames"))))
        comparison_plot(grasps, GRASP_PLOT, ("synthetic", "real"),
                        f"Grasps of the synthetic training data ({len(synthetic)} segments) and the real takes")
        out["grasps"] = {"synthetic_segments": len(synthetic),
                         "rows": [{k: (round(v, 4) if isinstance(v, float) else v) for k, v in r.items()}
                                  for r in grasps.to_dict("records")]}
        timings["grasps"] = round(time.perf_counter() - t0, 1)
    out["conversion"] = conversion_summary(takes)
    counts = table.groupby("split")["frames"].agg(["count", "sum"])
    out["segments"] = {s: {"segments": int(counts.loc[s, "count"]), "frames": int(counts.loc[s, "sum"])}
                       for s in counts.index}
    out["objects"] = {"val": list(VAL_OBJECTS), "test": list(TEST_OBJECTS)}
    out["iv_pitch_m"] = cfg.iv_pitch
    return out


def main() -> int:
    return run_stage("real_benchmark", run, METRICS)


if __name__ == "__main__":
    exit_process(main())
