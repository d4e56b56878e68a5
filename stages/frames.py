"""DVC stage `frames`: canonicalized interaction segments at 30 fps -> data/frames/.

Reads the MoCap root of `data.source` (synthetic: data/raw_mocap; grab: `data.root`), the
synthesized ObMan sequences and, where `frames.real_roots` names them, the real captures
(data/real_mocap: only their train-object segments, origin "real", join the train split),
mirrors left hands to right, selects interaction segments and writes the frames cache
(pipeline/data/feature_cache.py) and metrics/frames.json.
"""

from __future__ import annotations

from pathlib import Path

from pipeline.data.frames import FrameParams
from pipeline.data.frames_build import build_frames
from pipeline.errors import exit_process
from pipeline.parallel import parallel_params
from pipeline.params import dataclass_params, hand_model_path, ParamsError, section
from stages.stage import run_stage

OUT_DIR = Path("data/frames")
METRICS = Path("metrics/frames.json")
STAGE_KEYS = ("workers", "obman_roots", "real_roots")   # the stage's own keys of `frames`; the rest are FrameParams


def frame_params(params: dict) -> FrameParams:
    """The frames' FrameParams: params.yaml ``frames`` less the stage's own keys (:data:`STAGE_KEYS`)."""
    cfg = {k: v for k, v in section(params, "frames").items() if k not in STAGE_KEYS}
    return dataclass_params(FrameParams, cfg, "frames")


def mocap_root(data: dict) -> str:
    """The MoCap root of ``data.source``: synthetic -> data/raw_mocap; grab, intercap -> data.root."""
    source = data.get("source", "synthetic")
    if source == "synthetic":
        return "data/raw_mocap"
    if source in ("grab", "intercap"):
        return str(data["root"])
    raise ParamsError(f"params.yaml: data.source must be synthetic, grab or intercap, got {source!r}")


def run(params: dict, timings: dict) -> dict:
    cfg = section(params, "frames")
    workers = int(cfg.get("workers", 2))
    obman_roots = [str(r) for r in cfg.get("obman_roots") or []]
    real_roots = [str(r) for r in cfg.get("real_roots") or []]
    data = section(params, "data")
    roots = {mocap_root(data): "mocap", **{r: "obman" for r in obman_roots}, **{r: "real" for r in real_roots}}
    if len(roots) != 1 + len(obman_roots) + len(real_roots):
        raise ParamsError("params.yaml: frames.obman_roots and frames.real_roots name a root twice")
    table = build_frames(roots, hand_model_path(params), OUT_DIR,
                         frame_params(params), workers, skip_bad=bool(data.get("skip_bad", False)),
                         smplx_model_dir=data.get("smplx_model_dir"), parallel=parallel_params(params),
                         train_only=("real",))
    summary = {"segments": int(len(table)), "frames": int(table["frames"].sum()),
               "per_split": {k: int(v) for k, v in table.groupby("split")["frames"].sum().items()},
               "segments_per_split": {k: int(v) for k, v in table["split"].value_counts().items()},
               "objects": int(table["object"].nunique()), "mirrored_fraction": round(float(table["mirrored"].mean()), 3),
               "obman_frames": int(table.loc[table["origin"] == "obman", "frames"].sum()),
               "real_frames": int(table.loc[table["origin"] == "real", "frames"].sum())}
    return summary


def main() -> int:
    return run_stage("frames", run, METRICS)


if __name__ == "__main__":
    exit_process(main())
