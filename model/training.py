"""The two training stages' settings and runs: datasets over the caches, the networks of a
profile, :func:`model.train.train`, and window-level validation errors.

``train_init_net`` trains a :class:`model.init_net.JointInitNet` on the train windows of the
frames + cube caches (optionally only some objects: the k-fold models of ``init_joints``);
``train_disp_net`` a :class:`model.disp_net.JointDisplacementNet` on the windows of the
sphere cache (the initialized joints and their sphere features). Both validate on the val
split (unseen objects) every epoch. A checkpoint is resumed only when the settings and a
fingerprint of the cache files (:func:`cache_fingerprint`) match.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass
from functools import partial
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import torch

from model.dataset import WindowDataset
from model.device import check_device, resolve_device
from model.disp_net import JointDisplacementNet
from model.init_net import JointInitNet
from model.losses import DISP_LOSSES, disp_batch_loss, init_batch_loss
from model.profiles import disp_net_profile, init_net_profile
from model.train import TrainConfig, TrainResult, seed_everything, train
from pipeline.data.feature_cache import check_schema, column_array, read_sequences


@dataclass(frozen=True)
class InitTrainParams:
    """params.yaml ``train_init``. Published: epochs 500, batch 16, lr 5e-4, t0 50,
    eta_min 5e-5, cube_points 2000, profile "paper". threads: torch intra-op threads;
    workers: DataLoader processes (0: in the training process); cache_segments: decoded
    segments each dataset keeps (see :class:`model.dataset.WindowDataset`); device: auto | cpu |
    cuda (:func:`model.device.resolve_device`); shape_input: the network reads each
    sequence's subject shape (MANO beta), dropped to zeros for a ``shape_dropout`` share of
    the training sequences (see :class:`model.init_net.JointInitNet`); real_repeat: each
    training window of a real capture (segments of origin ``real``) is drawn this many times
    an epoch (:class:`model.dataset.WindowDataset`)."""

    profile: str = "default"
    epochs: int = 10
    batch_size: int = 32
    lr: float = 2e-3
    t0: int = 10
    eta_min: float = 5e-5
    seed: int = 0
    cube_points: int = 128
    use_synthetic: bool = True
    window: int = 10
    stride: int = 10
    threads: int = 1
    workers: int = 0
    cache_segments: int = 1024
    device: str = "auto"
    select_best: bool = False    # keep the lowest-val-loss weights instead of the last
    shape_input: bool = True
    shape_dropout: float = 0.5
    real_repeat: int = 1

    def __post_init__(self) -> None:
        check_device(self.device, "train_init")
        if not 0.0 <= self.shape_dropout <= 1.0:
            raise ValueError(f"train_init.shape_dropout must be in [0, 1], got {self.shape_dropout}")
        if self.real_repeat < 1:
            raise ValueError(f"train_init.real_repeat must be >= 1, got {self.real_repeat}")


@dataclass(frozen=True)
class DispTrainParams:
    """params.yaml ``train_disp``; as :class:`InitTrainParams`, plus ``enabled`` (False: the
    "w/o displacement" ablation -- the model file holds a network whose output layer is
    zero, so its displacement is exactly 0) and ``use_attention`` (False: per-token MLP
    layers, the "w/o attention" ablation) and ``real_repeat`` as the initializer's."""

    enabled: bool = True
    profile: str = "default"
    use_attention: bool = True
    loss: str = "distance"       # mse (the paper's) | distance (mean joint distance): model.losses.DISP_LOSSES
    surface_weight: float = 0.3  # weight of model.losses.surface_distance_loss added to it (0: none)
    select_best: bool = True
    epochs: int = 8
    batch_size: int = 16
    lr: float = 1e-3
    t0: int = 8
    eta_min: float = 5e-5
    seed: int = 0
    use_synthetic: bool = True
    window: int = 30
    stride: int = 15
    threads: int = 1
    workers: int = 0
    cache_segments: int = 1024
    device: str = "auto"
    real_repeat: int = 1

    def __post_init__(self) -> None:
        check_device(self.device, "train_disp")
        if self.real_repeat < 1:
            raise ValueError(f"train_disp.real_repeat must be >= 1, got {self.real_repeat}")


def train_config(params: InitTrainParams | DispTrainParams) -> TrainConfig:
    """The loop's settings of a training section, its device resolved (``cpu`` or ``cuda``)."""
    name = "train_init" if isinstance(params, InitTrainParams) else "train_disp"
    return TrainConfig(epochs=params.epochs, batch_size=params.batch_size, lr=params.lr, t0=params.t0,
                       eta_min=params.eta_min, seed=params.seed, num_workers=params.workers,
                       device=resolve_device(params.device, name).type, select_best=params.select_best)


def cache_fingerprint(*dirs: str | Path) -> str:
    """sha256 over the relative names and bytes of every Parquet file under ``dirs`` (a
    checkpoint's data tag: the caches it was trained on)."""
    h = hashlib.sha256()
    for d in dirs:
        d = Path(d)
        for f in sorted(d.rglob("*.parquet")):
            h.update(f.relative_to(d).as_posix().encode())
            with open(f, "rb") as fh:
                for block in iter(lambda: fh.read(1 << 22), b""):
                    h.update(block)
    return h.hexdigest()


def train_objects(frames_dir: str | Path) -> list[str]:
    """The objects of the train split's segments, sorted."""
    seqs = read_sequences(frames_dir)
    return sorted(seqs.loc[seqs["split"] == "train", "object"].unique().tolist())


def init_net_for(params: InitTrainParams, hand=None) -> JointInitNet:
    """A fresh initializer of ``params``' profile; with ``shape_input`` it reads the shape
    space of ``hand`` (the hand model; required then)."""
    if not params.shape_input:
        return JointInitNet(**init_net_profile(params.profile))
    return JointInitNet(**init_net_profile(params.profile), shape_dim=hand.num_betas,
                        shape_dropout=params.shape_dropout)


def train_init_net(frames_dir: str | Path, cube_dir: str | Path, params: InitTrainParams, run_dir: str | Path,
                   *, live_dir: str | Path | None = None, objects: tuple[str, ...] | None = None,
                   progress: bool = True, hand=None) -> TrainResult:
    """Train the initializer on the train windows (of ``objects`` only, when given),
    validating on the val split; checkpoints in ``run_dir``, DVCLive in ``live_dir``;
    ``hand``: the hand model, whose shape space gives the segments' betas (needed with
    ``params.shape_input``)."""
    if params.shape_input and hand is None:   # refused before any data is read
        raise ValueError("train_init.shape_input needs the hand model (its shape space)")
    if params.threads:
        torch.set_num_threads(params.threads)
    shape_hand = hand if params.shape_input else None
    train_set = WindowDataset(frames_dir, cube_dir, ("train",), params.window, params.stride,
                              include_synthetic=params.use_synthetic, cube_points=params.cube_points, objects=objects,
                              cache_size=params.cache_segments, hand=shape_hand, real_repeat=params.real_repeat)
    val_set = WindowDataset(frames_dir, cube_dir, ("val",), params.window, params.stride,
                            include_synthetic=False, cube_points=params.cube_points, cache_size=params.cache_segments,
                            hand=shape_hand)
    if not len(train_set):
        raise ValueError(f"{frames_dir}: no training windows of {params.window} frames")
    seed_everything(params.seed)
    model = init_net_for(params, hand)
    start_at_mean_pose(model, mean_joints(train_set))
    tag = cache_fingerprint(frames_dir, cube_dir) + f"|objects={list(objects) if objects else None}"
    if params.real_repeat != 1:
        tag += f"|real_repeat={params.real_repeat}"
    return train(model, train_set, init_batch_loss, train_config(params), run_dir,
                 val_dataset=val_set if len(val_set) else None, live_dir=live_dir,
                 progress=progress, data_tag=tag)


def mean_joints(dataset: WindowDataset) -> np.ndarray:
    """Mean ground-truth joints (21,3) over every frame of the dataset's segments (wrist
    frame, metres); reads only the joints column."""
    total, count = np.zeros((21, 3)), 0
    for file, group in dataset.sequences.groupby("file"):
        pf = pq.ParquetFile(dataset.frames_dir / file)
        for rg in group["row_group"]:
            joints = column_array(pf.read_row_group(int(rg), columns=["joints_local"]), "joints_local", np.float64)
            total += joints.reshape(-1, 21, 3).sum(0)
            count += len(joints)
    return total / max(count, 1)


def start_at_mean_pose(model: JointInitNet, joints: np.ndarray, weight_scale: float = 0.01) -> None:
    """Start the initializer at the mean pose: its output layer's bias = the mean joints
    (21,3) (the wrist row dropped: it is fixed at 0) and its weights scaled by
    ``weight_scale``. PyTorch's default init of that layer puts the first outputs tens of
    centimetres off (a first-epoch loss 50x the mean pose's)."""
    with torch.no_grad():
        bias = np.asarray(joints)[1:].reshape(-1) / model.length_scale  # the head's output is in length units
        model.head[-1].bias.copy_(torch.as_tensor(bias, dtype=torch.float32))
        model.head[-1].weight.mul_(weight_scale)


def sphere_radius(frames_dir: str | Path, sphere_dir: str | Path) -> float:
    """The sensor radius (m) recorded in the sphere cache (every file must agree)."""
    radii = {float(check_schema(Path(sphere_dir) / f, "sphere")["radius"])
             for f in read_sequences(frames_dir)["file"].unique()}
    if len(radii) != 1:
        raise ValueError(f"{sphere_dir}: files written with different radii {sorted(radii)} (rerun the sphere stage)")
    return radii.pop()


def build_disp_net(template_joints, params: DispTrainParams, use_sensor: bool) -> JointDisplacementNet:
    """The displacement network of ``params`` (seeded by ``params.seed``); with
    ``params.enabled`` False its output layer is zero (displacement exactly 0)."""
    seed_everything(params.seed)
    model = JointDisplacementNet(template_joints, **disp_net_profile(params.profile),
                                 use_attention=params.use_attention, use_sensor=use_sensor)
    # start near zero displacement (the default init of the output layer moves the joints
    # by about one length_scale); exactly zero, and untrained, when disabled
    with torch.no_grad():
        model.out.weight.mul_(0.01 if params.enabled else 0.0)
        model.out.bias.zero_()
    return model


def train_disp_net(frames_dir: str | Path, cube_dir: str | Path, sphere_dir: str | Path, template_joints,
                   params: DispTrainParams, run_dir: str | Path, *, live_dir: str | Path | None = None,
                   progress: bool = True) -> TrainResult:
    """Train the displacement network on the train windows of the sphere cache (a radius of
    0 in the cache turns the sensor features off), validating on val."""
    if params.threads:
        torch.set_num_threads(params.threads)
    sets = [WindowDataset(frames_dir, cube_dir, (split,), params.window, params.stride,
                          include_synthetic=params.use_synthetic if split == "train" else False,
                          sphere_dir=sphere_dir, with_cube=False, cache_size=params.cache_segments,
                          real_repeat=params.real_repeat if split == "train" else 1)
            for split in ("train", "val")]
    if not len(sets[0]):
        raise ValueError(f"{frames_dir}: no training windows of {params.window} frames")
    model = build_disp_net(template_joints, params, use_sensor=sphere_radius(frames_dir, sphere_dir) > 0)
    if params.loss not in DISP_LOSSES:
        raise ValueError(f"train_disp.loss must be one of {', '.join(DISP_LOSSES)}, got {params.loss!r}")
    if params.surface_weight < 0:
        raise ValueError(f"train_disp.surface_weight must be >= 0, got {params.surface_weight}")
    tag = cache_fingerprint(frames_dir, sphere_dir) + f"|loss={params.loss}"
    if params.surface_weight:
        tag += f"|surface={params.surface_weight}"
    if params.real_repeat != 1:
        tag += f"|real_repeat={params.real_repeat}"
    return train(model, sets[0], partial(disp_batch_loss, kind=params.loss, surface_weight=params.surface_weight),
                 train_config(params), run_dir,
                 val_dataset=sets[1] if len(sets[1]) else None, live_dir=live_dir,
                 progress=progress, data_tag=tag)


def window_mpjpe(disp_model: JointDisplacementNet, dataset: WindowDataset, batch_size: int = 16) -> dict[str, float]:
    """MPJPE (mm, over the 21 joints and every frame of every window) of the initialized
    joints and of the refined joints on a dataset with a sphere cache."""
    loader = torch.utils.data.DataLoader(dataset, batch_size=batch_size, shuffle=False)
    total = np.zeros(2)
    count = 0
    disp_model.eval()
    dev = next(disp_model.parameters()).device
    with torch.no_grad():
        for batch in loader:
            batch = {k: v.to(dev) if isinstance(v, torch.Tensor) else v for k, v in batch.items()}
            out = disp_model(batch["init_joints"], batch["sphere"], batch["sphere_mask"]).joints
            for i, pred in enumerate((batch["init_joints"], out)):
                total[i] += float((pred - batch["joints"]).norm(dim=-1).sum())
            count += batch["joints"].shape[0] * batch["joints"].shape[1] * batch["joints"].shape[2]
    return {"init_mpjpe_mm": 1000 * total[0] / max(count, 1), "refined_mpjpe_mm": 1000 * total[1] / max(count, 1)}
