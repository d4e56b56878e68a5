"""TOCH (object-centric spatio-temporal correspondence), CPU-sized, as the paper adapts it:
the ground-truth wrist trajectory is given and the "noisy" input field comes from a flat hand
placed at that wrist; the network denoises the field; the hand pose is fitted to the denoised
field with the wrist kept (facts: ../shared/BASELINES.md).

Features per segment (:func:`extract`): ``input`` (T,P,5), the field of the flat hand (zero
pose, zero shape, global orientation = the wrist rotation, joint 0 at the wrist position);
on the train split also ``target`` (T,P,5), the field of the ground-truth hand (the
subject's template posed by the frames' MANO parameters). P object points: a farthest point
sample of the object's surface sample, in the object frame (:mod:`model.baselines.toch.field`).
The rays are cast on a decimated hand (``ray_faces`` triangles whose vertices are template
vertices, posed by the same skinning), so corr still refers to the full template.
Network: :mod:`model.baselines.toch.net` (ours besides TOCH: it also sees each object point in
the wrist's frame, computed from the wrist trajectory and the object pose at training and
prediction time, and its corr / dist heads are offsets from the input field's); hand fit:
:mod:`model.baselines.toch.fit`, on the points of confident mask and |dist| <= fit_max_dist.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from torch.utils.data import Dataset

from model.baselines.toch.field import (
    closest_template_faces,
    correspondence_field,
    decimated_faces,
    farthest_point_sampling,
)
from model.baselines.toch.fit import fit_pose, hand_joints
from model.baselines.toch.net import TochNet, field_loss
from model.baselines.toch.net import build as build_net
from model.train import TrainConfig, seed_everything
from model.train import train as train_loop
from pipeline.geometry.rotations import matrix_to_axis_angle
from pipeline.hand.layer import HandModel


@dataclass(frozen=True)
class Params:
    """TOCH's settings (features, network, training, hand fit)."""

    n_points: int = 256                 # object points per segment (farthest point sample)
    max_dist: float = 0.1               # m: longest valid ray
    ray_faces: int = 1000               # triangles of the decimated hand the rays are cast on (0: all)
    target_shape: str = "subject"       # target field's hand: "subject" template or "zero" shape
    window: int = 30                    # frames per network window
    train_stride: int = 30              # frames between training windows
    predict_stride: int = 15            # frames between inference windows (overlaps averaged)
    enc_widths: tuple[int, ...] = (16, 32)       # encoder point blocks (after the 11 or 17 inputs)
    gru_hidden: int = 64                # encoder bidirectional GRU
    latent: int = 32                    # latent per frame
    dec_hidden: int = 32                # decoder bidirectional GRU
    dec_widths: tuple[int, ...] = (32,)          # decoder point blocks (before the 5 outputs)
    input_skip: bool = True             # the decoder also sees each point's input field (ours)
    wrist_input: bool = True            # the network also sees each point in the wrist's frame (ours)
    residual: bool = True               # corr / dist heads: offsets from the input's where it has a hit (ours)
    pos_weight: float = 6.0
    w_corr: float = 20.0
    w_dist: float = 5.0
    time_reverse: float = 0.5           # probability of a time-reversed training window
    epochs: int = 6
    batch_size: int = 16
    lr: float = 8e-4
    t0: int = 6                         # cosine period (epochs): one decay over the run
    eta_min: float = 1e-4
    seed: int = 0
    threads: int = 1
    mask_threshold: float = 0.9         # predicted mask probability (pos_weight 6 inflates it)
    fit_steps: int = 40
    fit_lr: float = 0.1
    fit_w_smooth: float = 0.1
    fit_w_prior: float = 1e-5
    fit_max_dist: float = 0.01          # m: only points of |predicted dist| <= this are fitted
    fit_pca: int = 0                    # 0: fit the 45-D axis-angle pose; n: n PCA coefficients
    fit_betas: bool = False             # fit one shape per segment (start and prior: the train mean)
    fit_w_betas: float = 1e-3

    def __post_init__(self) -> None:
        if self.target_shape not in ("subject", "zero"):
            raise ValueError(f"baselines.toch.target_shape must be 'subject' or 'zero', got {self.target_shape!r}")
        if self.n_points < 1 or self.window < 1 or self.train_stride < 1 or self.predict_stride < 1:
            raise ValueError("baselines.toch: n_points, window and strides must be positive")


FEATURE_FIELDS = ("n_points", "max_dist", "ray_faces", "target_shape")


# ----------------------------------------------------------------------------- features

def object_points(scene, n_points: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The segment's P object points (P,3) and normals (P,3), object frame, metres, and the
    network's geometry input (P,6) float32: (point - sample centre) / sample radius, normal."""
    obj = scene.points
    idx = farthest_point_sampling(obj.points, n_points)
    pts, nrm = obj.points[idx], obj.normals[idx]
    centre = (obj.points.min(0) + obj.points.max(0)) / 2
    geom = np.concatenate([(pts - centre) / obj.radius, nrm], -1).astype(np.float32)
    return pts, nrm, geom


def wrist_transl(hand: HandModel, wrist_pos: np.ndarray) -> np.ndarray:
    """MANO translation (T,3) putting joint 0 of the zero-shape hand at wrist_pos (T,3)."""
    rest0 = (hand.j_regressor[0] @ hand.v_template).detach().double().numpy()
    return np.asarray(wrist_pos, np.float64) - rest0



def _posed(hand: HandModel, global_orient: np.ndarray, hand_pose: np.ndarray, transl: np.ndarray) -> np.ndarray:
    dtype = hand.v_template.dtype
    with torch.no_grad():
        out = hand(*(torch.as_tensor(np.asarray(x, np.float64), dtype=dtype) for x in (global_orient, hand_pose)),
                   None, torch.as_tensor(np.asarray(transl, np.float64), dtype=dtype))
    return out.vertices.double().numpy()


def ray_faces(hand: HandModel, p: Params) -> np.ndarray:
    """(F',3) the hand's triangles the field's rays are cast on (template vertex ids)."""
    return decimated_faces(hand.v_template.double().numpy(), hand.faces.numpy(), p.ray_faces)


def input_field(scene, hand: HandModel, p: Params, faces: np.ndarray | None = None,
                points: tuple | None = None) -> np.ndarray:
    """(T,P,5) field of the flat hand at the given wrist (what inference is given); faces:
    :func:`ray_faces`, points: :func:`object_points` (computed when not given)."""
    s = scene.data.scene
    pts, nrm, _ = object_points(scene, p.n_points) if points is None else points
    go = matrix_to_axis_angle(np.asarray(s.wrist_rot, np.float64))
    verts = _posed(hand, go, np.zeros((len(go), 45)), wrist_transl(hand, s.wrist_pos))
    return correspondence_field(scene.mesh, pts, nrm, verts, ray_faces(hand, p) if faces is None else faces,
                                hand.v_template.double().numpy(), p.max_dist, s.object_rot, s.object_transl)


def target_field(scene, hand: HandModel, p: Params, faces: np.ndarray | None = None,
                 points: tuple | None = None) -> np.ndarray:
    """(T,P,5) field of the ground-truth hand (train split / validation only)."""
    d, s = scene.data, scene.data.scene
    pts, nrm, _ = object_points(scene, p.n_points) if points is None else points
    gt = hand
    if p.target_shape == "subject":
        gt = copy.deepcopy(hand)
        gt.v_template = torch.as_tensor(np.asarray(scene.seq["hand_template"], np.float64).reshape(-1, 3),
                                        dtype=hand.v_template.dtype)
    verts = _posed(gt, d.global_orient, d.hand_pose, d.transl)
    return correspondence_field(scene.mesh, pts, nrm, verts, ray_faces(hand, p) if faces is None else faces,
                                hand.v_template.double().numpy(), p.max_dist, s.object_rot, s.object_transl)


def extract(scene, hand: HandModel, p: Params) -> dict[str, np.ndarray]:
    """{"input": (T,P,5)} and, on the train split, {"target": (T,P,5)} float32."""
    faces, points = ray_faces(hand, p), object_points(scene, p.n_points)
    out = {"input": input_field(scene, hand, p, faces, points)}
    if str(scene.seq["split"]) == "train":
        out["target"] = target_field(scene, hand, p, faces, points)
    return out


# ----------------------------------------------------------------------------- network input

def wrist_frame_points(scene, points: np.ndarray, normals: np.ndarray) -> np.ndarray:
    """(T,P,6) float32: the object points (P,3) (object frame, m) x 10 and their normals (P,3)
    in the wrist's frame of each frame (from the wrist trajectory and the object pose: what
    inference is given)."""
    s = scene.data.scene
    rot = np.einsum("tji,tjk->tik", s.wrist_rot, s.object_rot)                   # R_w^T R_o
    pos = np.einsum("tij,pj->tpi", rot, points) + np.einsum("tji,tj->ti", s.wrist_rot,
                                                             s.object_transl - s.wrist_pos)[:, None]
    return np.concatenate([10 * pos, np.einsum("tij,pj->tpi", rot, normals)], -1).astype(np.float32)


def network_input(field: np.ndarray, geom: np.ndarray, local: np.ndarray | None = None) -> np.ndarray:
    """field (T,P,5) [mask, dist m, corr 3], geom (P,6), local (T,P,6) or None
    (:func:`wrist_frame_points`) -> (T,P,11 or 17) float32: xyz, mask, corr, 10 dist, normal,
    then local."""
    t = len(field)
    g = np.broadcast_to(geom, (t, *geom.shape))
    parts = [g[..., :3], field[..., :1], field[..., 2:5], 10 * field[..., 1:2], g[..., 3:]]
    return np.concatenate(parts + ([] if local is None else [local]), -1).astype(np.float32)


def segment_inputs(scene, p: Params) -> tuple[np.ndarray, np.ndarray | None]:
    """The network's per-segment inputs besides the field: geom (P,6) and, with
    p.wrist_input, the points in the wrist's frame (T,P,6)."""
    pts, nrm, geom = object_points(scene, p.n_points)
    return geom, wrist_frame_points(scene, pts, nrm) if p.wrist_input else None


class WindowDataset(Dataset):
    """Training windows: items {"x": (W,P,11 or 17), "geom": (P,6), "y": (W,P,5)} of the segments'
    (input field, target field, geometry[, points in the wrist's frame]), windows of W frames every ``stride``."""

    def __init__(self, segments: list[tuple], window: int, stride: int) -> None:
        self.segments = [(torch.from_numpy(network_input(f, g, *rest)), torch.from_numpy(np.ascontiguousarray(y)),
                          torch.from_numpy(g)) for f, y, g, *rest in segments]
        self.index = []
        for k, (x, _, _) in enumerate(self.segments):
            t = len(x)
            if t < window:
                continue
            starts = list(range(0, t - window + 1, stride))
            if starts[-1] != t - window:
                starts.append(t - window)
            self.index += [(k, s) for s in starts]
        self.window = window

    def __len__(self) -> int:
        return len(self.index)

    def __getitem__(self, i: int) -> dict[str, torch.Tensor]:
        k, s = self.index[i]
        x, y, g = self.segments[k]
        return {"x": x[s:s + self.window], "y": y[s:s + self.window], "geom": g}


def _loss_fn(p: Params):
    def loss(model, batch):
        x, y = batch["x"], batch["y"]
        if model.training and p.time_reverse > 0:
            flip = (torch.rand(len(x)) < p.time_reverse)[:, None, None, None]
            x, y = torch.where(flip, x.flip(1), x), torch.where(flip, y.flip(1), y)
        return field_loss(model(x, batch["geom"]), y, p.pos_weight, p.w_corr, p.w_dist)
    return loss


def build(config: dict) -> TochNet:
    return build_net(config)


def train(data, p: Params, run_dir, live_dir):
    """Train on data.train's (input, target) fields, select on data.val (its target fields are
    computed here from the ground truth). Returns (model, history)."""
    torch.set_num_threads(p.threads)
    train_segs = [(f["input"], f["target"], *segment_inputs(s, p)) for s, f in data.train]
    val_segs = [(f["input"], target_field(s, data.hand, p), *segment_inputs(s, p)) for s, f in data.val]
    seed_everything(p.seed)
    model = TochNet(17 if p.wrist_input else 11, p.enc_widths, p.gru_hidden, p.latent, p.dec_hidden, p.dec_widths,
                    p.input_skip, p.residual)
    poses = np.concatenate([s.data.hand_pose for s, _ in data.train])
    model.mean_pose.copy_(torch.as_tensor(poses.mean(0), dtype=torch.float32))
    templates = np.stack([np.asarray(s.seq["hand_template"], np.float64).reshape(-1, 3) for s, _ in data.train])
    model.mean_betas.copy_(torch.as_tensor(template_betas(data.hand, templates), dtype=torch.float32))
    config = TrainConfig(epochs=p.epochs, batch_size=p.batch_size, lr=p.lr, t0=p.t0, eta_min=p.eta_min, seed=p.seed,
                         select_best=True)
    result = train_loop(model, WindowDataset(train_segs, p.window, p.train_stride), _loss_fn(p), config,
                        Path(run_dir), val_dataset=WindowDataset(val_segs, p.window, p.window), live_dir=live_dir)
    return result.model, result.history   # no wall-clock seconds: the model file's bytes are reproducible


# ----------------------------------------------------------------------------- inference

def predict_field(model: TochNet, field: np.ndarray, geom: np.ndarray, window: int, stride: int,
                  local: np.ndarray | None = None) -> np.ndarray:
    """The denoised field (T,P,5) [mask probability, dist m, corr 3] of an input field (T,P,5):
    windows of ``window`` frames every ``stride`` (the last one ends at T), overlaps averaged
    (mask logits averaged before the sigmoid)."""
    t = len(field)
    x = torch.from_numpy(network_input(field, geom, local))
    g = torch.from_numpy(geom)[None]
    starts = [0] if t <= window else sorted(set(range(0, t - window + 1, stride)) | {t - window})
    acc = torch.zeros(t, field.shape[1], 5)
    count = torch.zeros(t, 1, 1)
    with torch.no_grad():
        xs = torch.stack([x[s:s + window] for s in starts])
        out = model(xs, g.expand(len(starts), *g.shape[1:]))
        for k, s in enumerate(starts):
            acc[s:s + window] += out[k]
            count[s:s + window] += 1
    out = (acc / count).numpy().astype(np.float64)
    res = np.empty_like(out)
    res[..., 0] = 1 / (1 + np.exp(-out[..., 0]))
    res[..., 1] = out[..., 4] / 10
    res[..., 2:] = out[..., 1:4]
    return res


def fit_field(scene, field: np.ndarray, hand: HandModel, p: Params, init_pose: np.ndarray,
              betas: np.ndarray | None = None) -> np.ndarray:
    """World joints (T,21,3) of the hand fitted to a field (T,P,5) [mask probability or 0/1,
    dist m, corr 3] with the wrist kept at the given trajectory; init_pose (45,) the start and
    prior, betas (S,) the shape (or the start of its fit). Fitted: the points of mask >
    p.mask_threshold and |dist| <= p.fit_max_dist."""
    s = scene.data.scene
    pts, nrm, _ = object_points(scene, p.n_points)
    frame, point = np.nonzero((field[..., 0] > p.mask_threshold) & (np.abs(field[..., 1]) <= p.fit_max_dist))
    template, faces = hand.v_template.double().numpy(), hand.faces.numpy()
    vids, bary = closest_template_faces(template, faces, field[frame, point, 2:])
    target_obj = pts[point] + field[frame, point, 1:2] * nrm[point]
    target = np.einsum("mij,mj->mi", s.object_rot[frame], target_obj) + s.object_transl[frame]
    basis = hand.hands_components[:p.fit_pca].double().numpy() if p.fit_pca else None
    pose, betas = fit_pose(hand, s.wrist_rot, s.wrist_pos, frame, vids, bary, target, init_pose, p.fit_steps,
                           p.fit_lr, p.fit_w_smooth, p.fit_w_prior, basis, betas, p.fit_betas, p.fit_w_betas)
    return hand_joints(hand, s.wrist_rot, s.wrist_pos, pose, betas)


def template_betas(hand: HandModel, templates: np.ndarray) -> np.ndarray:
    """Least-squares shape coefficients (S,) of the mean of templates (N,V,3) in the model's
    shape space."""
    d = (np.asarray(templates, np.float64).mean(0) - hand.v_template.double().numpy()).reshape(-1)
    return np.linalg.lstsq(hand.shapedirs.double().numpy().reshape(len(d), -1), d, rcond=None)[0]


def predict(model: TochNet, scene, features: dict[str, np.ndarray], hand: HandModel, p: Params) -> np.ndarray:
    """World joints (T,21,3) of the segment, metres: the denoised field of the flat-hand input,
    the hand fitted to it."""
    geom, local = segment_inputs(scene, p)
    field = predict_field(model, features["input"], geom, p.window, p.predict_stride, local)
    return fit_field(scene, field, hand, p, model.mean_pose.double().numpy(), model.mean_betas.double().numpy())
