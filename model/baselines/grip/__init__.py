"""GRIP (CNet -> RNet) with the hand trajectory given, CPU-sized (facts: ../shared/BASELINES.md;
contract: :mod:`model.baselines.common`).

Features (:func:`extract`, the same for every split: only the wrist trajectory and the object)
come from the zero-shape hand in MANO's mean pose (the hand model's ``hands_mean``) carried by
the given wrist: a basis of ``bps_points`` points uniform in the palm-side half ball of radius
``bps_radius`` around the mean hand's middle knuckle (joint 4), each exp(-5 d) of its distance to
the object (every distance here is to the first ``object_points`` of the object's sample, an
area-uniform subsample: GRIP's 2048 object points); ``n_field`` farthest-point hand vertices, exp(-50 d); the mean of those
distances over frames t .. t+horizon-1 and its velocity; the object's pose in the wrist frame and
the wrist's motion t -> t+1 (:func:`model.baselines.grip.features.wrist_features`).

Training (:func:`train`): CNet on ``window``-frame windows, then RNet on CNet's (frozen) outputs
of every frame; both with :func:`model.train.train`, keeping the weights of the lowest val loss.
Targets come from the ground-truth MANO hand_pose on the zero-shape hand (:func:`targets`).
Prediction (:func:`predict`): frame t reads position 1 of the window [t-1 .. t+W-2] (its latent is
z[t-1] + z[t]), RNet refines it, and the hand model posed with the refined finger rotations, the
given wrist rotation and the translation that puts its wrist joint at the given wrist gives the
21 joints.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import partial
from pathlib import Path

import numpy as np
import torch
from torch.utils.data import Dataset

from model.baselines.common import SegmentScene
from model.baselines.grip.features import (FPS, farthest_point_order, future_window, hemisphere_basis, mean_hand,
                                           object_distances, palm_normal, wrist_features)
from model.baselines.grip.net import GripNet, HandSubset, pose_matrices
from model.train import TrainConfig, seed_everything
from model.train import train as train_loop
from pipeline.geometry.object_frame import wrist_to_world
from pipeline.geometry.rotations import axis_angle_to_matrix, matrix_to_rotation_6d
from pipeline.geometry.sensors import ObjectPoints
from pipeline.hand.layer import HandModel

FEATURE_ORDER = ("bps", "verts", "dist_mean", "dist_vel", "wrist")


@dataclass(frozen=True)
class Params:
    """params.yaml ``baselines.grip``. Features: bps_points / bps_radius (m) / bps_seed of the
    half-ball basis; object_points: the object's sample points every distance is measured to
    (its first, an area-uniform subsample); n_field hand vertices (features and interaction field); horizon frames of
    the mean-distance window. Networks: width / latent / cnet_blocks / dropout of CNet,
    rnet_verts (CNet-mesh vertices RNet reads), rnet_width / rnet_blocks; loss_verts: the
    vertices of the vertex L1 losses (a farthest-point prefix: the n_field and rnet_verts ones
    are its first). Losses: weights of pose (MSE on rotation matrices), field (L1), vertices
    (L1, cm) and contact (L1 of the n_field vertices weighted by exp(-50 d_gt), cm); RNet's
    target blend w = sigmoid(blend_sharpness (blend_distance - min d_gt)), metres. Training:
    window frames, train_stride between CNet's training windows, rnet_stride between RNet's
    training frames, epochs of each net, batch_size (CNet windows), rnet_batch_size (frames),
    lr, eta_min (cosine decay over the epochs), seed, threads (torch intra-op)."""

    bps_points: int = 256
    bps_radius: float = 0.2
    bps_seed: int = 0
    object_points: int = 2048
    n_field: int = 99
    horizon: int = 10
    width: int = 512
    latent: int = 64
    cnet_blocks: int = 1
    dropout: float = 0.3
    rnet_verts: int = 256
    rnet_width: int = 512
    rnet_blocks: int = 2
    loss_verts: int = 256
    w_pose: float = 1.0
    w_field: float = 1.0
    w_vert: float = 1.0
    w_contact: float = 1.0
    blend_sharpness: float = 100.0
    blend_distance: float = 0.1
    window: int = 12
    train_stride: int = 12
    rnet_stride: int = 2
    cnet_epochs: int = 5
    rnet_epochs: int = 2
    batch_size: int = 64
    rnet_batch_size: int = 256
    lr: float = 1e-3
    eta_min: float = 5e-5
    seed: int = 0
    threads: int = 1

    def __post_init__(self) -> None:
        if not max(self.n_field, self.rnet_verts) <= self.loss_verts:
            raise ValueError("baselines.grip: loss_verts must be >= n_field and rnet_verts")
        if self.window < 2:
            raise ValueError("baselines.grip: window must be >= 2 (prediction reads its position 1)")


FEATURE_FIELDS = ("bps_points", "bps_radius", "bps_seed", "object_points", "n_field", "horizon")


def vertex_order(hand: HandModel, n: int) -> np.ndarray:
    """The first n (n,) of a farthest-point order of the mean hand's vertices."""
    return farthest_point_order(mean_hand(hand)[0], n)


def bps_basis(hand: HandModel, p: Params) -> np.ndarray:
    """The BPS points (bps_points,3) in the wrist frame (m): the half ball on the mean hand's palm side."""
    _, joints = mean_hand(hand)
    return hemisphere_basis(p.bps_points, p.bps_radius, joints[4], palm_normal(joints), p.bps_seed)


def extract(scene: SegmentScene, hand: HandModel, p: Params) -> dict[str, np.ndarray]:
    """One segment's features (float32): bps (T,bps_points) exp(-5 d); verts (T,n_field)
    exp(-50 d) of the mean hand's vertices; dist_mean (T,horizon) their mean distance (m) at
    frames t..t+horizon-1 and dist_vel (T,horizon) its change per second (m/s); wrist (T,18)."""
    s = scene.data.scene
    verts, _ = mean_hand(hand)
    local = np.concatenate([bps_basis(hand, p), verts[vertex_order(hand, p.n_field)]])
    d = object_distances(object_sample(scene, p.object_points), local, s.wrist_pos, s.wrist_rot, s.object_rot,
                         s.object_transl)
    d_bps, d_verts = d[:, :p.bps_points], d[:, p.bps_points:]
    mean = future_window(d_verts.mean(1), p.horizon + 1)
    f = {"bps": np.exp(-5 * d_bps), "verts": np.exp(-50 * d_verts), "dist_mean": mean[:, :-1],
         "dist_vel": np.diff(mean, axis=1) * FPS,
         "wrist": wrist_features(s.wrist_pos, s.wrist_rot, s.object_rot, s.object_transl)}
    return {k: v.astype(np.float32) for k, v in f.items()}


def stack_features(features: dict[str, np.ndarray]) -> np.ndarray:
    """The network's per-frame input (T,F) float32: the features in FEATURE_ORDER, flattened."""
    t = len(features["bps"])
    return np.concatenate([np.asarray(features[k], np.float32).reshape(t, -1) for k in FEATURE_ORDER], 1)


def object_sample(scene: SegmentScene, n: int) -> ObjectPoints:
    """The first n points of the segment's object sample (all of it when it has fewer)."""
    if len(scene.points) <= n:
        return scene.points
    return ObjectPoints(scene.points.points[:n], scene.points.normals[:n])


def wrist_frame_to_object(scene: SegmentScene, local: np.ndarray, n: int, frames: np.ndarray | None = None
                          ) -> np.ndarray:
    """Distances (F,K) m of wrist-frame points local (F,K,3) of the segment's frames ``frames``
    (F,) (default all) to the first n points of its object sample."""
    s = scene.data.scene
    f = slice(None) if frames is None else frames
    return object_distances(object_sample(scene, n), local, s.wrist_pos[f], s.wrist_rot[f], s.object_rot[f],
                            s.object_transl[f])


def targets(scene: SegmentScene, sub: HandSubset, n_field: int, n_object: int) -> dict[str, np.ndarray]:
    """The ground truth of one segment on the zero-shape hand: rot (T,15,3,3) the MANO finger
    rotations, v (T,K,3) the subset's vertices in the wrist frame (m), d (T,n_field) distances
    (m) of its first n_field vertices to the object."""
    rot = axis_angle_to_matrix(torch.as_tensor(scene.data.hand_pose, dtype=torch.float32).reshape(-1, 15, 3))
    with torch.no_grad():
        v = sub.vertices(rot)
    d = wrist_frame_to_object(scene, v[:, :n_field].double().numpy(), n_object)
    return {"rot": rot.numpy(), "v": v.numpy(), "d": d.astype(np.float32)}


class WindowSet(Dataset):
    """Windows of ``window`` consecutive frames of the concatenated segments (indices clamped
    to the segment), starting every ``stride`` frames from frame -1 of each segment."""

    def __init__(self, arrays: dict[str, np.ndarray], bounds: list[tuple[int, int]], window: int, stride: int) -> None:
        self.arrays = {k: torch.as_tensor(v) for k, v in arrays.items()}
        idx = []
        for lo, hi in bounds:
            for s in range(lo - 1, hi - window + 2, stride):
                idx.append(np.clip(np.arange(s, s + window), lo, hi - 1))
        self.index = torch.as_tensor(np.stack(idx))

    def __len__(self) -> int:
        return len(self.index)

    def __getitem__(self, i: int) -> dict[str, torch.Tensor]:
        return {k: v[self.index[i]] for k, v in self.arrays.items()}


class FrameSet(Dataset):
    """One item per frame of the given arrays."""

    def __init__(self, arrays: dict[str, np.ndarray]) -> None:
        self.arrays = {k: torch.as_tensor(v) for k, v in arrays.items()}

    def __len__(self) -> int:
        return len(next(iter(self.arrays.values())))

    def __getitem__(self, i: int) -> dict[str, torch.Tensor]:
        return {k: v[i] for k, v in self.arrays.items()}


def cnet_loss(cnet, batch: dict, sub: HandSubset, p: Params) -> torch.Tensor:
    """CNet's loss on a batch of windows: x (B,W,F), rot (B,W,15,3,3), v (B,W,K,3) m,
    d (B,W,n_field) m."""
    pose, field = cnet(batch["x"])
    rot = pose_matrices(pose).flatten(0, 1)
    gt = batch["rot"].flatten(0, 1)
    near = torch.exp(-50 * batch["d"]).flatten(0, 1)
    err = (sub.vertices(rot) - batch["v"].flatten(0, 1)).abs() * 100                                     # cm
    return (p.w_pose * (rot - gt).pow(2).mean() + p.w_field * (field.flatten(0, 1) - near).abs().mean()
            + p.w_vert * err.mean() + p.w_contact * (err[:, :p.n_field] * near[..., None]).mean())


def rnet_loss(rnet, batch: dict, sub: HandSubset, p: Params) -> torch.Tensor:
    """RNet's loss on frames: L1 (cm) of its vertices to batch["target"] (N,K,3) m."""
    rot = pose_matrices(rnet(batch["pose"], batch["near"]))
    return ((sub.vertices(rot) - batch["target"]).abs() * 100).mean()


def cnet_frames(cnet, x: np.ndarray | torch.Tensor, batch: int = 4096) -> torch.Tensor:
    """CNet's pose 6-D (T,15,6) for every frame of one segment's input x (T,F): position 1 of
    the window starting at t-1 (clamped), i.e. the decoded z[max(t-1,0)] + z[t]."""
    x = torch.as_tensor(x)
    was = cnet.training
    cnet.eval()
    with torch.no_grad():
        z = torch.cat([cnet.encoder(x[i:i + batch]) for i in range(0, len(x), batch)])
        z = z[torch.clamp(torch.arange(len(x)) - 1, min=0)] + z
        pose = torch.cat([cnet.pose_head(cnet.decoder(z[i:i + batch])) for i in range(0, len(z), batch)])
    cnet.train(was)
    return pose.reshape(-1, 15, 6) + cnet.pose_offset


def rnet_inputs(cnet, scene: SegmentScene, x: np.ndarray, sub: HandSubset, p: Params,
                frames: np.ndarray | None = None) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """For the segment's frames ``frames`` (F,) (default all): CNet's pose 6-D (F,15,6), its
    mesh's subset vertices (F,K,3) in the wrist frame (m) and exp(-50 d) (F,rnet_verts) of the
    first rnet_verts of them to the object."""
    pose = cnet_frames(cnet, x)
    if frames is not None:
        pose = pose[torch.as_tensor(frames)]
    with torch.no_grad():
        v = sub.vertices(pose_matrices(pose))
    d = wrist_frame_to_object(scene, v[:, :p.rnet_verts].double().numpy(), p.object_points, frames)
    return pose, v, torch.as_tensor(np.exp(-50 * d), dtype=torch.float32)


def _split_arrays(split, sub: HandSubset, p: Params) -> tuple[dict[str, np.ndarray], list[tuple[int, int]]]:
    parts, bounds, n = [], [], 0
    for scene, features in split:
        x = stack_features(features)
        parts.append({"x": x, **targets(scene, sub, p.n_field, p.object_points)})
        bounds.append((n, n + len(x)))
        n += len(x)
    return {k: np.concatenate([part[k] for part in parts]) for k in parts[0]}, bounds


def _rnet_arrays(cnet, split, arrays: dict[str, np.ndarray], bounds: list[tuple[int, int]], sub: HandSubset,
                 p: Params, stride: int) -> dict[str, np.ndarray]:
    """RNet's items, every ``stride``-th frame of each segment: CNet's pose (N,15,6), near
    (N,rnet_verts) and the target vertices (N,K,3) w GT + (1 - w) CNet, w = sigmoid(blend_sharpness
    (blend_distance - min d_gt)) per frame."""
    poses, nears, verts, rows = [], [], [], []
    for (scene, features), (lo, hi) in zip(split, bounds):
        frames = np.arange(0, hi - lo, stride)
        pose, v, near = rnet_inputs(cnet, scene, stack_features(features), sub, p, frames)
        poses.append(pose.numpy()), verts.append(v.numpy()), nears.append(near.numpy()), rows.append(lo + frames)
    rows = np.concatenate(rows)
    w = (1 / (1 + np.exp(-p.blend_sharpness * (p.blend_distance - arrays["d"][rows].min(1)))))[:, None, None]
    return {"pose": np.concatenate(poses), "near": np.concatenate(nears),
            "target": (w * arrays["v"][rows] + (1 - w) * np.concatenate(verts)).astype(np.float32)}


def train(data, p: Params, run_dir: str | Path, live_dir: str | Path) -> tuple[GripNet, list[dict]]:
    """CNet, then RNet on CNet's outputs; each keeps its lowest-val-loss epoch. The history
    holds both nets' epochs (``stage``: cnet | rnet). Checkpoints and DVCLive logs go to
    ``run_dir/<net>`` and ``live_dir/<net>``."""
    torch.set_num_threads(p.threads)
    run_dir, live_dir = Path(run_dir), Path(live_dir)
    sub = HandSubset.of(data.hand, vertex_order(data.hand, p.loss_verts))
    train_arrays, train_bounds = _split_arrays(data.train, sub, p)
    has_val = bool(data.val)      # a tiny project may have no val split: train without selection
    val_arrays, val_bounds = _split_arrays(data.val, sub, p) if has_val else (None, None)
    seed_everything(p.seed)
    model = GripNet(train_arrays["x"].shape[1], p.width, p.latent, p.cnet_blocks, p.n_field, p.dropout,
                    p.rnet_verts, p.rnet_width, p.rnet_blocks)
    model.cnet.pose_offset.copy_(torch.as_tensor(matrix_to_rotation_6d(train_arrays["rot"]).mean(0)))
    history = []

    def config(epochs: int, batch: int) -> TrainConfig:
        return TrainConfig(epochs=epochs, batch_size=batch, lr=p.lr, t0=max(epochs, 1), eta_min=p.eta_min,
                           seed=p.seed, select_best=has_val)

    result = train_loop(model.cnet, WindowSet(train_arrays, train_bounds, p.window, p.train_stride),
                        partial(cnet_loss, sub=sub, p=p), config(p.cnet_epochs, p.batch_size), run_dir / "cnet",
                        val_dataset=WindowSet(val_arrays, val_bounds, p.window, p.window) if has_val else None,
                        live_dir=live_dir / "cnet")
    history += [{"stage": "cnet", **h} for h in result.history]
    model.cnet.eval()
    rnet_train = _rnet_arrays(model.cnet, data.train, train_arrays, train_bounds, sub, p, p.rnet_stride)
    rnet_val = _rnet_arrays(model.cnet, data.val, val_arrays, val_bounds, sub, p, 1) if has_val else None
    result = train_loop(model.rnet, FrameSet(rnet_train), partial(rnet_loss, sub=sub, p=p),
                        config(p.rnet_epochs, p.rnet_batch_size), run_dir / "rnet",
                        val_dataset=FrameSet(rnet_val) if has_val else None,
                        live_dir=live_dir / "rnet")
    history += [{"stage": "rnet", **h} for h in result.history]
    return model.eval(), history


def build(config: dict) -> GripNet:
    return GripNet(**config)


def predict(model: GripNet, scene: SegmentScene, features: dict[str, np.ndarray], hand: HandModel, p: Params
            ) -> np.ndarray:
    """The 21 joints (T,21,3) in the segment's world, metres: the hand model posed with RNet's
    finger rotations, the given wrist rotation and its wrist joint at the given wrist position,
    zero shape."""
    model.eval()
    sub = HandSubset.of(hand, vertex_order(hand, p.loss_verts))
    pose, _, near = rnet_inputs(model.cnet, scene, stack_features(features), sub, p)
    with torch.no_grad():
        local = HandSubset.of(hand, hand.tip_vertex_ids.numpy()).joints(pose_matrices(model.rnet(pose, near)))
    s = scene.data.scene
    return wrist_to_world(local.double().numpy(), s.wrist_pos, s.wrist_rot)
