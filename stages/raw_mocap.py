"""DVC stage `raw_mocap`: the MoCap sequences the pipeline learns from.

With `data.source: synthetic` (default) it synthesizes GRAB-format MoCap on the object
library into data/raw_mocap/ (GRAB's own layout: grab/s*/..., tools/...). With
`data.source: grab` it checks the user's GRAB tree at `data.root` through the reader (bad
files stop the stage unless `data.skip_bad`) and writes only the manifest. Both write
data/raw_mocap/manifest.parquet and metrics/raw_mocap.json.
"""

from __future__ import annotations

from pathlib import Path

import pandas as pd

from pipeline.atomic import atomic_path
from pipeline.data.grab import iter_grab
from pipeline.data.intercap.sequence import read_intercap_sequence
from pipeline.data.synth.mocap import MocapParams, synthesize_mocap
from pipeline.errors import exit_process
from pipeline.parallel import parallel_params
from pipeline.params import dataclass_params, hand_model_path, ParamsError, section
from stages.stage import run_stage

OUT_DIR = Path("data/raw_mocap")
METRICS = Path("metrics/raw_mocap.json")


def summarize(rows: pd.DataFrame) -> dict:
    written = rows[rows["written"]]
    out = {"planned": int(len(rows)), "written": int(len(written)),
           "per_split": {k: int(v) for k, v in written["split"].value_counts().items()},
           "left_fraction": round(float((written["side"] == "left").mean()), 3) if len(written) else 0.0,
           "frames": int(written["frames"].sum()) if len(written) else 0}
    if len(written):
        g = written["grasp_min_distance_mm"]
        out["grasp_closest_mm"] = {"median": round(float(g.median()), 3), "max": round(float(g.max()), 3)}
        out["grasp_penetration_mm"] = {"mean": round(float(written["grasp_penetration_mm"].mean()), 3),
                                       "max": round(float(written["grasp_penetration_mm"].max()), 3)}
        out["approach_closest_mm"] = {"min": round(float(written["approach_min_distance_mm"].min()), 2)}
        out["grasp_types"] = {k: int(v) for k, v in written["grasp_type"].value_counts().items()}
    return out


def run(params: dict, timings: dict) -> dict:
    data = section(params, "data")
    source = data.get("source", "synthetic")
    if source == "synthetic":
        cfg = dataclass_params(MocapParams, section(params, "raw_mocap"), "raw_mocap")
        rows = synthesize_mocap("data/objects", hand_model_path(params), OUT_DIR, cfg, parallel_params(params))
        summary = summarize(rows)
    elif source == "grab":
        records = list(iter_grab(data["root"], skip_bad=bool(data.get("skip_bad", False))))
        rows = pd.DataFrame([{"path": r.name, "side": r.side, "object": r.object_name, "frames": r.num_frames}
                             for r in records])
        summary = {"source": "grab", "root": str(data["root"]), "records": len(records)}
    elif source == "intercap":
        files = sorted(Path(data["root"]).glob("Res/*/*/*/res.pkl"))
        if not files:
            raise FileNotFoundError(f"{data['root']}: no InterCap sequences under Res/<sub>/<obj>/<seg>/res.pkl")
        records = [read_intercap_sequence(f, data.get("smplx_model_dir"), "right",
                                          hand_model_path=hand_model_path(params)) for f in files]
        rows = pd.DataFrame([{"path": str(f), "side": "right", "object": r.object_name, "frames": r.num_frames}
                             for f, r in zip(files, records)])
        summary = {"source": "intercap", "root": str(data["root"]), "records": len(records)}
    else:
        raise ParamsError(f"params.yaml: data.source must be synthetic, grab or intercap, got {source!r}")
    with atomic_path(OUT_DIR / "manifest.parquet") as tmp:
        rows.to_parquet(tmp, index=False)
    return summary


def main() -> int:
    return run_stage("raw_mocap", run, METRICS)


if __name__ == "__main__":
    exit_process(main())
