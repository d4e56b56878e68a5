"""DVC stage `tables`: the paper's comparison -> reports/tables.md and reports/plots/.

Table 1 (GEARS, GRIP, TOCH, ManipNet, GEARS's initializer and the mean pose) and the
ordering test (each method minus GEARS, 95 % paired bootstrap interval) for every split of
metrics/eval.json, beside the paper's GRAB numbers (:mod:`model.report_tables`); the Table 2
stand-in from metrics/size_benchmark.json (GEARS, GRIP, ManipNet on larger objects); the real
motion benchmark from metrics/real_benchmark.json (every method on real GRAB captures); Table 3
from the rows ``make tables`` recorded in reports/ablations/ (:mod:`model.ablations`; it
re-runs a row whose record was made for another upstream pipeline), each against this run's
full model (reports/segment_scores.json); the params behind each row.
"""

from __future__ import annotations

import json
from pathlib import Path

from model.ablations import full_model_digest, read_records
from model.baselines.common import METHODS
from model.report_tables import report, table_plot
from pipeline.atomic import atomic_dir, atomic_write_text
from pipeline.data.feature_cache import CacheError
from pipeline.errors import exit_process
from stages.stage import run_stage

EVAL = Path("metrics/eval.json")
SEGMENT_SCORES = Path("reports/segment_scores.json")
SIZE = Path("metrics/size_benchmark.json")
REAL = Path("metrics/real_benchmark.json")
ABLATIONS = Path("reports/ablations")
REPORT = Path("reports/tables.md")
PLOTS = Path("reports/plots")


def run(params: dict, timings: dict) -> None:
    if not EVAL.is_file():
        raise CacheError(f"{EVAL}: not found (run the evaluate stage)")
    scores = json.loads(EVAL.read_text())
    segments = json.loads(SEGMENT_SCORES.read_text()) if SEGMENT_SCORES.is_file() else None
    records = read_records(ABLATIONS)
    size_scores = json.loads(SIZE.read_text()) if SIZE.is_file() else None
    real_scores = json.loads(REAL.read_text()) if REAL.is_file() else None
    gears = {k: params.get(k) for k in ("train_init", "train_disp", "predict", "fit_mano")}
    settings = {"full": gears,
                **{m: {**params.get("baseline_features", {}).get(m, {}), **params.get("baselines", {}).get(m, {})}
                   for m in METHODS}}
    atomic_write_text(REPORT, report(scores, settings, records=records, segments=segments,
                                     size_scores=size_scores, base_scores=full_model_digest(segments) if segments else "",
                                     real_scores=real_scores))
    with atomic_dir(PLOTS) as tmp:
        for split, s in scores.items():
            table_plot(s, tmp / f"table1_{split}.png", f"Table 1 on the {split} objects (bars: 95 % interval of the "
                                                       f"difference to GEARS)")
    return None


def main() -> int:
    return run_stage("tables", run)


if __name__ == "__main__":
    exit_process(main())
