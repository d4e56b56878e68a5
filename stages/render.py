"""DVC stage `render`: pictures of the fitted hands -> plots/predict/{split}/.

For the first ``render.sequences`` segments of distinct objects of each of ``render.splits``
(data/fits/{split}.parquet, written by fit_mano): PNG stills of the ground truth beside every
fitted variant at ``render.frames`` frames, and for the ``video_splits`` an MP4 of the whole
segment (ground truth | full | init_only, the object in contact colours, each panel's PD and
C-IoU) (:mod:`model.segment_renders`). Nothing here is scored: the stage is apart from
``evaluate`` so that metrics/eval.json, and the Table 3 records keyed by its inputs, do not
depend on how the pictures are drawn.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path

import torch

from model.model_inputs import frames_fps
from model.segment_renders import render_split
from pipeline.atomic import atomic_dir
from pipeline.data.feature_cache import CacheError
from pipeline.errors import exit_process
from pipeline.hand.model_file import read_hand_model
from pipeline.parallel import parallel_params
from pipeline.params import ParamsError, dataclass_params, hand_model_path, section
from stages.stage import run_stage

FRAMES_DIR = Path("data/frames")
FITS_DIR = Path("data/fits")
PLOTS = Path("plots/predict")


@dataclass(frozen=True)
class RenderParams:
    """params.yaml ``render``: splits drawn (each needs data/fits/{split}.parquet), sequences
    (segments of distinct objects per split), frames (PNG stills per segment), video_splits
    (the splits whose drawn segments also get an MP4; each one of splits), workers (processes,
    one segment each), threads (torch, per process)."""

    splits: tuple[str, ...] = ("val", "test")
    sequences: int = 3
    frames: int = 2
    video_splits: tuple[str, ...] = ("test",)
    workers: int = 2
    threads: int = 1


def run(params: dict, timings: dict) -> None:
    cfg = dataclass_params(RenderParams, section(params, "render"), "render")
    if len(set(cfg.splits)) != len(cfg.splits):
        raise ParamsError(f"params.yaml: render.splits must name no split twice, got {list(cfg.splits)}")
    if not set(cfg.video_splits) <= set(cfg.splits):
        raise ParamsError(f"params.yaml: render.video_splits must be among render.splits {list(cfg.splits)}, "
                          f"got {list(cfg.video_splits)}")
    for split in cfg.splits:
        if not (FITS_DIR / f"{split}.parquet").is_file():
            raise CacheError(f"{FITS_DIR / f'{split}.parquet'}: no fits of split {split} "
                             f"(add it to predict.splits, or leave it out of render.splits)")
    torch.set_num_threads(cfg.threads)
    hand_data = read_hand_model(hand_model_path(params))
    fps = frames_fps(FRAMES_DIR)   # the videos' playback rate: the frames cache's own
    parallel = parallel_params(params)
    with atomic_dir(PLOTS) as plots:
        for split in cfg.splits:
            t0 = time.perf_counter()
            (plots / split).mkdir()
            render_split(hand_data, FRAMES_DIR, FITS_DIR / f"{split}.parquet", plots / split, split, fps,
                         cfg.sequences, cfg.frames, split in cfg.video_splits, cfg.workers, cfg.threads, parallel)
            timings[split] = round(time.perf_counter() - t0, 1)


def main() -> int:
    return run_stage("render", run)


if __name__ == "__main__":
    exit_process(main())
