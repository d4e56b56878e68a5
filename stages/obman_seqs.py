"""DVC stage `obman_seqs`: interpolated sequences from the static grasps, filtered by IV.

Writes data/obman_seqs/ in GRAB's layout (grab/s*/..., tools/...), its manifest.parquet and
metrics/obman_seqs.json (kept / dropped counts, the max-IV distribution).
"""

from __future__ import annotations

from pathlib import Path

from pipeline.atomic import atomic_path
from pipeline.data.synth.obman_seqs import ObmanSeqParams, synthesize_obman_sequences
from pipeline.errors import exit_process
from pipeline.parallel import parallel_params
from pipeline.params import dataclass_params, hand_model_path, section
from stages.stage import run_stage

OUT_DIR = Path("data/obman_seqs")
METRICS = Path("metrics/obman_seqs.json")


def run(params: dict, timings: dict) -> dict:
    cfg = dataclass_params(ObmanSeqParams, section(params, "obman_seqs"), "obman_seqs")
    rows, travel = synthesize_obman_sequences(hand_model_path(params), "data/raw_mocap", OUT_DIR, cfg,
                                              parallel_params(params))
    iv = rows["max_iv_cm3"]
    summary = {"grasps": int(len(rows)), "kept": int(rows["written"].sum()), "dropped": int((~rows["written"]).sum()),
               "iv_threshold_cm3": cfg.iv_threshold_cm3,
               "max_iv_cm3_quantiles": {str(q): round(float(iv.quantile(q)), 4) for q in (0.0, 0.25, 0.5, 0.75, 0.9, 1.0)},
               "wrist_travel_mm_per_frame": round(travel * 1e3, 3),
               "start_distance_m": round(travel * cfg.frames, 4)}
    with atomic_path(OUT_DIR / "manifest.parquet") as tmp:
        rows.to_parquet(tmp, index=False)
    return summary


def main() -> int:
    return run_stage("obman_seqs", run, METRICS)


if __name__ == "__main__":
    exit_process(main())
