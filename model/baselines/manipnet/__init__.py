"""ManipNet on MANO (a CPU-sized version of the published design; facts: ../shared/BASELINES.md):
an MLP that predicts the next frame's hand from the current hand, the wrist/object trajectory
and three object sensors (:mod:`model.baselines.manipnet.features`), rolled out
autoregressively.

- Features (``extract``): every split gets the pose-independent inputs, trajectory (T,21,15)
  and ambient (T,1000); the train split also the ground-truth pose (joints (T,21,3), rot6d
  (T,16,6)) and the pose sensors sensed at it (rays (T,K,P), dists (T,K,21)): teacher forcing.
- Training (``train``): sample t = (inputs at frame t) -> (frame t+1's joints and rot6d in
  frame t+1's wrist frame, and its 21 contact values clamp(d, 0, contact_far) / contact_far);
  MSE on z-scored outputs, Adam with cosine annealing; the val split's teacher-forced loss
  is logged every epoch (its inputs sensed in ``train`` from its ground truth) and, with
  ``select_best``, the lowest one's weights kept -- off by default: the teacher-forced loss
  does not rank the weights by what counts, the rollout. The current pose is perturbed by
  Gaussian noise (``pose_noise`` standard deviations of each input dimension) while
  training, so the rollout learns to recover from its own errors (the pose sensors stay
  those of the clean pose).
- Inference (``predict``): the hand starts at frame 0 in the mean first-frame pose of the
  training segments, refined by ``warmup_steps`` predictions at frame 0, then each frame's
  prediction is the next frame's current hand, its pose sensors sensed online. No post-hoc IK.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from torch.utils.data import Dataset

from model.baselines.manipnet.features import (SurfaceProbe, future_frames, grid_centres, hand_geometry,
                                               ambient_sensor, pose_features, pose_sensors, trajectory_features)
from model.baselines.manipnet.net import ManipNet
from model.train import TrainConfig, seed_everything
from model.train import train as train_loop
from pipeline.geometry.object_frame import wrist_to_world
from pipeline.geometry.rotations import matrix_to_rotation_6d, rotation_6d_to_matrix


@dataclass(frozen=True)
class Params:
    """params.yaml ``baselines.manipnet`` (lengths m, times s)."""

    fps: float = 30.0                 # the frames cache's rate
    traj_samples: int = 21            # trajectory samples over t-traj_span .. t+traj_span
    traj_span: float = 0.5
    grid_cells: int = 10              # ambient grid: cells per side
    grid_side: float = 0.18           # ambient grid: cube side
    grid_palm_offset: float = 0.04    # grid centre: rest middle knuckle + this toward the palm
    grid_finger_offset: float = 0.02  # ... + this along the fingers
    ray_vertices: int = 100           # palm-side vertices of the ray sensor
    sensor_times: int = 6             # ray/distance sensors at this many times over t .. t+sensor_span
    sensor_span: float = 0.5
    ray_far: float = 0.10             # ray sensor clamp outside
    ray_inside: float = 0.02          # ray sensor clamp inside (as -ray_inside)
    dist_far: float = 0.10            # joint distance clamp
    contact_far: float = 0.03         # output contact value: clamp(d, 0, contact_far) / contact_far
    encoder: int = 256                # each encoder's width (concatenated: 3x)
    layers: int = 3                   # dense-residual layers
    dropout: float = 0.1
    pose_noise: float = 2.0           # training noise on the current pose, in its standard deviations
    epochs: int = 6
    batch_size: int = 256
    lr: float = 1e-3
    eta_min: float = 1e-5
    seed: int = 0
    select_best: bool = False         # keep the lowest teacher-forced val loss (False: the last epoch)
    threads: int = 1
    warmup_steps: int = 0             # predictions at frame 0 refining the start pose


FEATURE_FIELDS = ("fps", "traj_samples", "traj_span", "grid_cells", "grid_side", "grid_palm_offset",
                  "grid_finger_offset", "ray_vertices", "sensor_times", "sensor_span", "ray_far", "ray_inside",
                  "dist_far")
POSE_DIM = 21 * 3 + 16 * 6


def _steps(p: Params) -> np.ndarray:
    """Frame offsets (K,) of the sensor times."""
    return np.round(np.linspace(0.0, p.sensor_span, p.sensor_times) * p.fps).astype(np.int64)


def _pose_sensor_arrays(scene, hand, p: Params, rot6d: np.ndarray, joints: np.ndarray, geom=None, probe=None):
    """Pose sensors of every frame's hand (rot6d (T,16,6), joints (T,21,3)) -> rays (T,K,P), dists (T,K,21)."""
    geom = hand_geometry(hand, p.ray_vertices) if geom is None else geom
    probe = SurfaceProbe(scene.mesh, scene.points) if probe is None else probe
    s = scene.data.scene
    frames = future_frames(len(joints), _steps(p))
    return pose_sensors(probe, geom, rotation_6d_to_matrix(rot6d.astype(np.float64)), joints.astype(np.float64),
                        frames, s.wrist_pos, s.wrist_rot, s.object_rot, s.object_transl, p.ray_far, p.ray_inside,
                        p.dist_far)


def _ground_truth(scene, hand, p: Params, geom=None) -> dict[str, np.ndarray]:
    """Teacher-forcing features of a segment from its ground truth."""
    d = scene.data
    out = pose_features(d.hand_pose, d.joints_local)
    out["rays"], out["dists"] = _pose_sensor_arrays(scene, hand, p, out["rot6d"], out["joints"], geom)
    return out


def extract(scene, hand, p: Params) -> dict[str, np.ndarray]:
    """A segment's cached features (module docstring); the ground-truth ones on the train split only."""
    s = scene.data.scene
    geom = hand_geometry(hand, p.ray_vertices)
    centre, _ = grid_centres(geom, p.grid_cells, p.grid_side, p.grid_palm_offset, p.grid_finger_offset)
    out = {"trajectory": trajectory_features(s.wrist_pos, s.wrist_rot, s.object_rot, s.object_transl,
                                             scene.points.points.mean(0), p.fps, p.traj_samples, p.traj_span),
           "ambient": ambient_sensor(scene.points, s.wrist_pos, s.wrist_rot, s.object_rot, s.object_transl, centre,
                                     p.grid_cells, p.grid_side)}
    if str(scene.seq["split"]) == "train":
        out.update(_ground_truth(scene, hand, p, geom))
    return {k: np.asarray(v, np.float32) for k, v in out.items()}


BLOCKS = {"pose": ("joints", "rot6d"), "traj": ("trajectory",), "sensors": ("ambient", "rays", "dists")}


def _stats(tensors: dict[str, torch.Tensor], sizes: dict[str, list[int]], floor: float,
           target_floor: float = 0.01) -> dict:
    """Per-dimension mean and std of each network input/output; a dimension's std is floored
    at ``floor`` (``target_floor`` for the output) x the std of its whole feature (sizes:
    each block's features' widths, in order), so a nearly constant input is not blown up."""
    out = {}
    for name, x in tensors.items():
        floor_here = target_floor if name == "target" else floor
        mean, std = x.mean(0), x.std(0)
        start = 0
        for width in sizes[name]:
            part = slice(start, start + width)
            std[part] = std[part].clamp_min(floor_here * float(x[:, part].std()) + 1e-8)
            start += width
        out[name] = (mean, std)
    return out


def _inputs(f: dict[str, np.ndarray], t: slice | np.ndarray) -> dict[str, np.ndarray]:
    """Network inputs of frames t: pose (n,159), traj (n,21*15), sensors (n,G+K*P+K*21)."""
    n = lambda x: x[t].reshape(len(x[t]), -1)
    return {"pose": np.concatenate([n(f["joints"]), n(f["rot6d"])], 1), "traj": n(f["trajectory"]),
            "sensors": np.concatenate([n(f["ambient"]), n(f["rays"]), n(f["dists"])], 1)}


def _samples(segments: list[dict[str, np.ndarray]], p: Params) -> dict[str, torch.Tensor]:
    """Teacher-forced pairs of consecutive frames of every segment, stacked."""
    parts: dict[str, list[np.ndarray]] = {"pose": [], "traj": [], "sensors": [], "target": []}
    for f in segments:
        t = len(f["joints"])
        if t < 2:
            continue
        x = _inputs(f, slice(0, t - 1))
        nxt = slice(1, t)
        contact = np.clip(f["dists"][nxt, 0], 0.0, p.contact_far) / p.contact_far
        x["target"] = np.concatenate([f["joints"][nxt].reshape(t - 1, -1), f["rot6d"][nxt].reshape(t - 1, -1),
                                      contact], 1)
        for k, v in x.items():
            parts[k].append(v.astype(np.float32))
    return {k: torch.from_numpy(np.concatenate(v, 0)) for k, v in parts.items()}


class _Pairs(Dataset):
    def __init__(self, tensors: dict[str, torch.Tensor]) -> None:
        self.tensors = tensors

    def __len__(self) -> int:
        return len(self.tensors["target"])

    def __getitem__(self, i: int) -> dict[str, torch.Tensor]:
        return {k: v[i] for k, v in self.tensors.items()}


def _loss(noise: float):
    def loss_fn(model, batch: dict) -> torch.Tensor:
        pose = batch["pose"]
        net = getattr(model, "module", model)
        if model.training and noise > 0:
            pose = pose + torch.randn_like(pose) * noise * net.pose_std
        pred = model(pose, batch["traj"], batch["sensors"])
        return torch.mean((pred - net.normalize("target", batch["target"])) ** 2)
    return loss_fn


def build(config: dict) -> ManipNet:
    return ManipNet(**config)


def train(data, p: Params, run_dir: str | Path, live_dir: str | Path | None = None):
    """Train on ``data.train``'s teacher-forced pairs, keep the weights of the lowest val loss
    (val's teacher-forced inputs sensed here from its ground truth) -> (model, history)."""
    if p.threads:
        torch.set_num_threads(p.threads)
    geom = hand_geometry(data.hand, p.ray_vertices)
    train_set = _samples([f for _, f in data.train], p)
    val_feats = [{**f, **_ground_truth(s, data.hand, p, geom)} for s, f in data.val]
    val_set = _samples(val_feats, p) if val_feats else None
    seed_everything(p.seed)
    model = ManipNet(train_set["pose"].shape[1], train_set["traj"].shape[1], train_set["sensors"].shape[1],
                     train_set["target"].shape[1], p.encoder, p.layers, p.dropout)
    first = data.train[0][1]
    sizes = {k: [int(np.prod(first[f].shape[1:])) for f in names] for k, names in BLOCKS.items()}
    sizes["target"] = [63, 96, 21]
    model.set_stats(_stats(train_set, sizes, 0.2))
    model.start_pose.copy_(torch.from_numpy(np.mean([_inputs(f, slice(0, 1))["pose"][0] for _, f in data.train], 0)))
    config = TrainConfig(epochs=p.epochs, batch_size=p.batch_size, lr=p.lr, t0=max(p.epochs, 1), eta_min=p.eta_min,
                         seed=p.seed, select_best=p.select_best and val_set is not None)
    result = train_loop(model, _Pairs(train_set), _loss(p.pose_noise), config, run_dir,
                        val_dataset=None if val_set is None else _Pairs(val_set), live_dir=live_dir)
    return result.model, result.history


def _orthonormal(rot6d: np.ndarray) -> np.ndarray:
    """(…,6) -> rotation matrices (…,3,3) (Gram-Schmidt)."""
    return rotation_6d_to_matrix(np.asarray(rot6d, np.float64))


@torch.no_grad()
def predict(model: ManipNet, scene, features: dict[str, np.ndarray], hand, p: Params) -> np.ndarray:
    """The autoregressive rollout -> world joints (T,21,3) float64, metres (module docstring).
    Runs on one torch thread (restored after): one frame at a time is matrix-vector work, a
    second thread only adds overhead (several times slower on a shared 2-core machine)."""
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        return _rollout(model, scene, features, hand, p)
    finally:
        torch.set_num_threads(threads)


@torch.no_grad()
def _rollout(model: ManipNet, scene, features: dict[str, np.ndarray], hand, p: Params) -> np.ndarray:
    model.eval()
    s = scene.data.scene
    t_total = len(features["trajectory"])
    geom = hand_geometry(hand, p.ray_vertices)
    probe = SurfaceProbe(scene.mesh, scene.points)
    steps = _steps(p)
    start = model.start_pose.double().numpy()
    joints = start[:63].reshape(21, 3).copy()
    rot = _orthonormal(start[63:POSE_DIM].reshape(16, 6))
    traj = torch.tensor(features["trajectory"].reshape(t_total, -1))
    ambient = features["ambient"]
    out = np.zeros((t_total, 21, 3))

    def step(t: int, joints: np.ndarray, rot: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        frames = np.minimum(t + steps, t_total - 1)[None]
        rays, dists = pose_sensors(probe, geom, rot[None], joints[None], frames, s.wrist_pos, s.wrist_rot,
                                   s.object_rot, s.object_transl, p.ray_far, p.ray_inside, p.dist_far)
        pose = np.concatenate([joints.ravel(), matrix_to_rotation_6d(rot).ravel()])
        sensors = np.concatenate([ambient[t], rays.ravel(), dists.ravel()])
        y = model.denormalize(model(torch.tensor(pose[None], dtype=torch.float32), traj[t:t + 1],
                                    torch.tensor(sensors[None], dtype=torch.float32)))[0].double().numpy()
        nxt = y[:63].reshape(21, 3).copy()
        nxt[0] = 0.0                                   # the wrist is the frame's origin
        return nxt, _orthonormal(y[63:POSE_DIM].reshape(16, 6))

    for _ in range(p.warmup_steps):
        joints, rot = step(0, joints, rot)
    for t in range(t_total):
        out[t] = joints
        if t + 1 < t_total:
            joints, rot = step(t, joints, rot)
    return wrist_to_world(out, s.wrist_pos, s.wrist_rot)
