"""DVC stage `sphere`: the sphere sensor at the initialized joints -> data/sphere/.

For every frame, up to ``sensor.sphere.k`` object samples within ``sensor.sphere.radius`` of
each joint of data/init_joints (indices into data/cube/objects.parquet), with the joints'
template-frame rotations from the analytic IK against the hand's flat, zero-shape joints
(the same template the displacement network uses). Writes metrics/sphere.json.
"""

from __future__ import annotations

from pathlib import Path

from model.disp_net import template_joints
from pipeline.data.sensor_cache import SphereParams, build_sphere
from pipeline.errors import exit_process
from pipeline.hand.layer import load_hand_model
from pipeline.parallel import parallel_params
from pipeline.params import dataclass_params, hand_model_path, section
from stages.stage import run_stage

FRAMES_DIR = Path("data/frames")
CUBE_DIR = Path("data/cube")
INIT_DIR = Path("data/init_joints")
OUT_DIR = Path("data/sphere")
METRICS = Path("metrics/sphere.json")


def run(params: dict, timings: dict) -> dict:
    cfg = dataclass_params(SphereParams, section(section(params, "sensor"), "sphere", "params.yaml: sensor"),
                           "sensor.sphere")
    template = template_joints(load_hand_model(hand_model_path(params))).numpy()
    stats = build_sphere(FRAMES_DIR, CUBE_DIR, INIT_DIR, OUT_DIR, cfg, template, parallel_params(params))
    frames = int(stats["frames"].sum())
    files = list(OUT_DIR.rglob("part-0.parquet"))
    summary = {"frames": frames, "segments": int(len(stats)), "radius": cfg.radius, "k": cfg.k,
               "points_per_frame": round(float(stats["points"].sum() / frames), 1),
               "joints_with_points_per_frame": round(float(stats["joints_with_points"].sum() / frames), 2),
               "bytes_per_frame": round(sum(f.stat().st_size for f in files) / frames, 1)}
    return summary


def main() -> int:
    return run_stage("sphere", run, METRICS)


if __name__ == "__main__":
    exit_process(main())
