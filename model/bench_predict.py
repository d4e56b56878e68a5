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
from model.inference import GearsPredictor, InferenceParams, Trajectory, canonical_scene, fit_hand
from model.init_net import JointInitNet
from model.predict_io import load_predictor
from model.predictions import read_segment, segment_object_mesh, split_sequences
from model.profiles import disp_net_profile, init_net_profile
from pipeline.geometry.rotations import matrix_to_axis_angle
from pipeline.hand.layer import load_hand_model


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


def run_predict_bench(model_dir: str | Path, hand_path: str | Path, frames_dir: str | Path, threads: int = 1,
                      repeats: int = 5, frames: int = 30, params: InferenceParams = InferenceParams()) -> dict:
    """Run and print the benchmark with the inference settings ``params`` (``gears``
    passes params.yaml's); returns the figures (seconds)."""
    torch.set_num_threads(threads)
    model_dir = Path(model_dir)
    if (model_dir / "init.pt").is_file() and (model_dir / "disp.pt").is_file():
        predictor, nets = load_predictor(model_dir, hand_path, params), f"trained ({model_dir})"
    else:
        torch.manual_seed(0)
        hand = load_hand_model(hand_path)
        predictor = GearsPredictor(JointInitNet(**init_net_profile("default")),
                                   JointDisplacementNet(template_joints(hand), **disp_net_profile("default")),
                                   hand, params)
        nets = "untrained default-profile"
    traj, mesh, what = bench_window(frames_dir, frames)
    med, best, pred = _timed(lambda: predictor.predict(traj, mesh, "bench"), repeats)
    target = pred.network_joints
    scene = canonical_scene(traj, params.fps)

    def fit_alone():
        track = ObjectTrack.from_mesh(mesh, scene.object_rot, scene.object_transl)
        return fit_hand(predictor.hand, target, params.fit, track)

    fit_med, fit_best, _ = _timed(fit_alone, repeats)
    print(f"torch {torch.__version__}, {torch.get_num_threads()} thread(s); {nets} networks; "
          f"window: {traj.num_frames} frames of {what} ({len(mesh.faces)} object faces)")
    print(f"  whole method (sensors, networks, MANO fit, mesh): median {med:.3f} s, best {best:.3f} s")
    print(f"  of which the MANO fit alone (penetration {params.fit.penetration:g}): "
          f"median {fit_med:.3f} s, best {fit_best:.3f} s")
    print(f"  fit error {pred.fit_error_mm:.2f} mm")
    return {"median_s": med, "best_s": best, "fit_median_s": fit_med, "fit_best_s": fit_best}
