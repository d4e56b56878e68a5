"""DVC stage `size_benchmark`: GEARS, GRIP and ManipNet on larger objects (a stand-in for the
paper's Table 2 on InterCap, which needs no licensed data) -> metrics/size_benchmark.json.

The objects (:mod:`model.size_benchmark`): the library's test objects (data/objects) scaled
x1p5 and x2 (``size_benchmark.scales``: 1.5, 2) and a few ``large`` ones of 30-60 cm
(``size_benchmark.large``), as an object library; ``size_benchmark.takes`` sequences of each
by the dataset's own synthesizer (params ``raw_mocap`` but for the seed, counts and workers);
frames and cube caches made with the dataset's params (``frames``, ``sensor.cube``); GEARS
(models/init.pt + models/disp.pt, the ``predict`` stage's code and params) and each of
``size_benchmark.methods`` (models/baselines/<method>.pt, the ``predict_baseline`` stage's
code and params) on every segment; the ``fit_mano`` fit of each; the ``evaluate`` stage's
scoring. Work data (library, GRAB-layout takes, caches, predictions, fits, per-segment
scores) goes to data/size_benchmark/, replaced whole. metrics/size_benchmark.json holds per
group (``x1.5``, ``x2``, ``large``) a :func:`model.scoring.summary`: ``full`` is GEARS,
each baseline by its name, ``minus_full`` each baseline minus GEARS with a 95 % paired
bootstrap interval over segments. The objects derive from test objects: report, never tune.
"""

from __future__ import annotations

import dataclasses
import time
from pathlib import Path

import torch

from model.baselines import grip, manipnet  # noqa: F401  (the methods this stage can run)
from model.baselines.common import load_baseline
from model.baselines.settings import method_params
from model.inference_params import inference_params
from model.scoring import METRIC_KEYS, score_split
from model.size_benchmark import (GEARS, SizeBenchmarkParams, benchmark_mocap_params, benchmark_split, build_caches,
                                  fit_methods, group_summaries, plan_objects, predict_methods, read_benchmark_objects,
                                  write_benchmark_library)
from model.trained_predictor import load_predictor
from pipeline.atomic import atomic_dir, atomic_path
from pipeline.data.objects import ObjectsParams
from pipeline.data.sensor_cache import cube_params
from pipeline.data.synth.mocap import MocapParams, synthesize_mocap
from pipeline.errors import exit_process
from pipeline.hand.layer import load_hand_model
from pipeline.hand.model_file import read_hand_model
from pipeline.parallel import parallel_params
from pipeline.params import dataclass_params, hand_model_path, section
from stages.frames import frame_params
from stages.stage import run_stage

OBJECTS_DIR = Path("data/objects")
INIT_MODEL = Path("models/init.pt")
DISP_MODEL = Path("models/disp.pt")
BASELINE_MODELS = Path("models/baselines")
WORK_DIR = Path("data/size_benchmark")
METRICS = Path("metrics/size_benchmark.json")


def run(params: dict, timings: dict) -> dict:
    cfg = dataclass_params(SizeBenchmarkParams, section(params, "size_benchmark"), "size_benchmark")
    torch.set_num_threads(cfg.threads)
    parallel = parallel_params(params)
    hand_path = hand_model_path(params)
    # every input is checked before the work starts: models, their params, the sections read
    predictor = load_predictor(INIT_MODEL, DISP_MODEL, hand_path, params)
    baselines = {m: (load_baseline(BASELINE_MODELS / f"{m}.pt", m)[0], method_params(params, m)) for m in cfg.methods}
    fit = dataclasses.replace(inference_params(params).fit, workers=cfg.workers)
    library = dataclass_params(ObjectsParams, section(params, "objects"), "objects")
    mocap = dataclass_params(MocapParams, section(params, "raw_mocap"), "raw_mocap")
    frames, cube = frame_params(params), cube_params(params)
    plan = plan_objects(OBJECTS_DIR, cfg)
    with atomic_dir(WORK_DIR) as work:
        t0 = time.perf_counter()
        index = write_benchmark_library(OBJECTS_DIR, plan, work / "objects", library.sample_points, library.seed)
        names = list(index["name"])
        takes = synthesize_mocap(work / "objects", hand_path, work / "mocap",
                                 benchmark_mocap_params(mocap, names, cfg.takes, cfg.seed, cfg.workers), parallel)
        with atomic_path(work / "mocap" / "manifest.parquet") as tmp:
            takes.to_parquet(tmp, index=False)
        timings["synthesis"] = round(time.perf_counter() - t0, 1)
        t0 = time.perf_counter()
        build_caches(work / "mocap", hand_path, work, frames, cube, cfg.workers, parallel)
        timings["caches"] = round(time.perf_counter() - t0, 1)
        t0 = time.perf_counter()
        split = benchmark_split(names)
        predictions = predict_methods(predictor, baselines, hand_path, work / "frames", work / "cube", split, work,
                                      str(INIT_MODEL), cfg.workers, parallel)
        timings["predict"] = round(time.perf_counter() - t0, 1)
        t0 = time.perf_counter()
        fits, fit_rows = fit_methods(load_hand_model(hand_path), work / "frames", predictions, split, work / "fits",
                                     fit, parallel)
        timings["fit"] = round(time.perf_counter() - t0, 1)
        t0 = time.perf_counter()
        scores = score_split(read_hand_model(hand_path), work / "frames", fits, split, cfg.iv_pitch,
                             (GEARS, *cfg.methods), workers=cfg.workers, threads=cfg.threads, parallel=parallel)
        with atomic_path(work / "scores.parquet") as tmp:   # per segment and method: the segment means
            scores[["variant", "sequence", "object", "frames", *METRIC_KEYS]].to_parquet(tmp, index=False)
        groups = group_summaries(scores, read_benchmark_objects(work / "objects"))
        timings["score"] = round(time.perf_counter() - t0, 1)
    written = takes[takes["written"]]
    return {**groups, "takes": {"planned": len(takes), "written": len(written),
                                "frames_120fps": int(written["frames"].sum()) if len(written) else 0},
            "fit_error_mm": {v: round(float((g["fit_error_mm"] * g["frames"]).sum() / g["frames"].sum()), 3)
                             for v, g in fit_rows.groupby("variant")},
            "iv_pitch_m": cfg.iv_pitch}


def main() -> int:
    return run_stage("size_benchmark", run, METRICS)


if __name__ == "__main__":
    exit_process(main())
