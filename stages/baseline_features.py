"""DVC stage `baseline_features@METHOD`: a Table 1 baseline's input features -> data/baseline_features/METHOD/.

For every split of the frames cache (train, val, test): the method's ``extract``
(:mod:`model.baselines`) per segment, fanned out per object (``baselines.workers``
processes, or Ray: ``parallel``) with the feature settings ``baseline_features.METHOD``
(recorded in the files; the training settings live in ``baselines.METHOD``, which this stage
does not depend on). Writes
``{split}.parquet`` (:func:`model.baselines.common.write_features`) and
metrics/baseline_features/METHOD.json (frames per split).
"""

from __future__ import annotations

import time
from pathlib import Path

from model.baselines.runs import extract_split
from model.baselines.settings import extraction_workers, method_params
from model.predictions import read_sequences
from pipeline.atomic import atomic_dir
from pipeline.errors import exit_process
from pipeline.parallel import parallel_params
from pipeline.params import hand_model_path
from model.baselines.common import METHODS
from stages.foreach import run_stage

# A run's item names its method's package, model.baselines.<item>, imported when the stage runs
# it (model.baselines.method_module); tests/import_graph.py lists that package in the item's deps.
ITEM_PACKAGE = "model.baselines"

FRAMES_DIR = Path("data/frames")
CUBE_DIR = Path("data/cube")
OUT_ROOT = Path("data/baseline_features")


def run(params: dict, timings: dict, method: str) -> dict:
    p = method_params(params, method)
    workers = extraction_workers(params)
    parallel = parallel_params(params)
    hand_path = hand_model_path(params)
    splits = sorted(set(read_sequences(FRAMES_DIR)["split"]))
    summary = {}
    with atomic_dir(OUT_ROOT / method) as tmp:
        for split in splits:
            t0 = time.perf_counter()
            summary[split] = extract_split(method, p, hand_path, FRAMES_DIR, CUBE_DIR, split,
                                           tmp / f"{split}.parquet", workers, parallel)
            timings[split] = round(time.perf_counter() - t0, 1)
    return {"frames": summary}


def main() -> int:
    return run_stage("baseline_features", run, Path("metrics/baseline_features/{item}.json"), METHODS)


if __name__ == "__main__":
    exit_process(main())
