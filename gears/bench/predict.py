"""``gears bench predict``: seconds for one window through the whole method, MANO fit included.

The window is the first ``frames`` frames of the first test segment of the frames cache
(its object mesh, as the segment sees it) when there is one, else a hand approaching a
10 cm box. The networks come from ``model_dir`` (init.pt, disp.pt) when present, else
untrained default-profile ones (the same cost). Prints the median and best of ``repeats``
runs of :meth:`GearsPredictor.predict`, and of the fit alone on the same target (with the
object's distance grid, as in the method).
"""

from __future__ import annotations

import statistics
import time
from pathlib import Path

import numpy as np
import torch
import trimesh

from model.disp_net import JointDisplacementNet, template_joints
from model.fit_mano import ObjectTrack
from model.inference_params import inference_params
from model.init_net import JointInitNet
from model.model_inputs import CubeInputs, SensorSettings, file_sha256
from model.predictions import read_segment, segment_object_mesh, split_sequences
from model.predictor import GearsPredictor, fit_hand
from model.profiles import disp_net_profile, init_net_profile
from model.sensor_inputs import canonical_scene
from model.trained_predictor import load_predictor
from model.training import InitTrainParams
from model.trajectory import Trajectory
from pipeline.data.sensor_cache import CubeParams, SphereParams, rest_cube_center
from pipeline.geometry.rotations import matrix_to_axis_angle
from pipeline.hand.layer import load_hand_model
from pipeline.params import dataclass_params


def bench_window(frames_dir: str | Path, frames: int) -> tuple[Trajectory, trimesh.Trimesh, str]:
    """(trajectory, mesh, description) of the benchmark window."""
    frames_dir = Path(frames_dir)
    if (frames_dir / "sequences.parquet").is_file():
        seqs = split_sequences(frames_dir, "test")
        seqs = seqs[seqs["frames"] >= frames]
        if len(seqs):
            seq = seqs.iloc[0]
            seg = read_segment(frames_dir, seq)
            sl = slice(0, frames)
            traj = Trajectory(seg.scene.wrist_pos[sl], matrix_to_axis_angle(seg.scene.wrist_rot[sl]),
                              seg.scene.object_transl[sl], seg.scene.object_rot[sl], 30.0, "right")
            return traj, segment_object_mesh(frames_dir, str(seq["object"]), bool(seq["mirrored"])), seg.name
    t = np.linspace(0.0, 1.0, frames)[:, None]
    wrist = np.array([0.20, -0.02, 0.03]) * (1 - t) + np.array([0.11, -0.02, 0.03]) * t
    traj = Trajectory(wrist, np.tile([0.0, 0.0, np.pi / 2], (frames, 1)), np.zeros((frames, 3)),
                      np.tile(np.eye(3), (frames, 1, 1)), 30.0, "right")
    return traj, trimesh.creation.box((0.1, 0.1, 0.1)), "approach to a 10 cm box"


def _timed(fn, repeats: int) -> tuple[float, float, object]:
    result = fn()  # warm-up
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        result = fn()
        times.append(time.perf_counter() - start)
    return statistics.median(times), min(times), result


def untrained_settings(params: dict, hand_path: str | Path) -> SensorSettings:
    """The sensor settings of untrained networks: params.yaml's (``frames.fps``,
    ``sensor.cube``, ``sensor.sphere``, ``train_init.cube_points``), else their defaults."""
    sensor = params.get("sensor") or {}
    cube = dataclass_params(CubeParams, sensor.get("cube") or {}, "sensor.cube")
    sphere = dataclass_params(SphereParams, sensor.get("sphere") or {}, "sensor.sphere")
    points = dataclass_params(InitTrainParams, params.get("train_init") or {}, "train_init").cube_points
    center = rest_cube_center(hand_path) if cube.center is None else tuple(float(c) for c in cube.center)
    fps = float((params.get("frames") or {}).get("fps", 30.0))
    return SensorSettings(fps, CubeInputs(cube.side, center, points, cube.max_wrist_distance), cube.sample_points,
                          cube.seed, sphere.radius, sphere.k, file_sha256(hand_path))


def run_predict_bench(model_dir: str | Path, hand_path: str | Path, frames_dir: str | Path, threads: int = 1,
                      repeats: int = 5, frames: int = 30, params: dict | None = None,
                      source: str = "params.yaml") -> dict:
    """Run and print the benchmark; ``params``: a params.yaml dict (read from ``source``)
    with the ``predict`` / ``fit_mano`` settings (trained networks take their sensor settings
    from their files, see :func:`model.trained_predictor.load_predictor`; untrained ones from
    :func:`untrained_settings`); returns the figures (seconds)."""
    torch.set_num_threads(threads)
    params = params or {}
    model_dir = Path(model_dir)
    if (model_dir / "init.pt").is_file() and (model_dir / "disp.pt").is_file():
        predictor = load_predictor(model_dir / "init.pt", model_dir / "disp.pt", hand_path, params, source, "--hand")
        nets = f"trained ({model_dir})"
    else:
        torch.manual_seed(0)
        hand = load_hand_model(hand_path)
        predictor = GearsPredictor(JointInitNet(**init_net_profile("default")),
                                   JointDisplacementNet(template_joints(hand), **disp_net_profile("default")),
                                   hand, untrained_settings(params, hand_path), inference_params(params))
        nets = "untrained default-profile"
    fit = predictor.params.fit
    traj, mesh, what = bench_window(frames_dir, frames)
    med, best, pred = _timed(lambda: predictor.predict(traj, mesh, "bench"), repeats)
    target = pred.network_joints
    scene = canonical_scene(traj, predictor.sensors.fps)

    def fit_alone():
        track = ObjectTrack.from_mesh(mesh, scene.object_rot, scene.object_transl)
        return fit_hand(predictor.hand, target, fit, track)

    fit_med, fit_best, _ = _timed(fit_alone, repeats)
    print(f"torch {torch.__version__}, {torch.get_num_threads()} thread(s); {nets} networks; "
          f"window: {traj.num_frames} frames of {what} ({len(mesh.faces)} object faces)")
    print(f"  whole method (sensors, networks, MANO fit, mesh): median {med:.3f} s, best {best:.3f} s")
    print(f"  of which the MANO fit alone (penetration {fit.penetration:g}): "
          f"median {fit_med:.3f} s, best {fit_best:.3f} s")
    print(f"  fit error {pred.fit_error_mm:.2f} mm")
    return {"median_s": med, "best_s": best, "fit_median_s": fit_med, "fit_best_s": fit_best}
