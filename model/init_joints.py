"""The initializer's joints for every frame, and how the train split's are made test-like.

The Joint Initialization Network is per frame, so it runs over whole segments (in chunks of
frames, :meth:`model.dataset.WindowDataset.segment_item`). On the train split it has seen
the objects and the very frames, so its error there is smaller than on unseen objects; the
displacement network must train on inputs that look like test-time inputs. ``train_mode``:

- ``noise``: the train predictions plus AR(1) noise per joint (isotropic), calibrated
  on the val split (unseen objects): the noise's variance is the excess of the val residual's
  mean square over the train residual's (so the train error matches the val error), its
  lag-1 autocorrelation that of the val residuals (network errors are slow: i.i.d. noise
  per frame would be easy to filter away and teach the wrong correction).
- ``kfold`` (params.yaml's): the train objects split into ``folds`` groups; a model trained on the other
  groups predicts each group's segments (unseen objects, as at test time). Costs ``folds``
  more trainings.
- ``none``: the train predictions as they are.

Val and test always get the model's plain predictions. Noise is drawn per segment from
``sequence_seed(seed, name)``: the same bytes whatever the order of work.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from model.dataset import WindowDataset
from model.device import check_device
from pipeline.data.feature_cache import init_joints_table, read_row_group, write_row_groups
from pipeline.data.frames import sequence_seed

TRAIN_MODES = ("noise", "kfold", "none")


@dataclass(frozen=True)
class InitJointsParams:
    """params.yaml ``init_joints``: train_mode (noise | kfold | none), folds (kfold), seed
    (noise), chunk_frames (frames per forward pass), threads (torch), device (auto | cpu | cuda),
    error_scale (a diagnosis, issue 16's ceiling: every split's stored joints are the truth plus
    this fraction of their error, :func:`scale_error`; 1 = the initializer's joints)."""

    train_mode: str = "kfold"
    folds: int = 2
    seed: int = 0
    chunk_frames: int = 512
    threads: int = 1
    device: str = "auto"
    error_scale: float = 1.0

    def __post_init__(self) -> None:
        check_device(self.device, "init_joints")
        if not 0.0 <= self.error_scale <= 1.0:
            raise ValueError(f"init_joints.error_scale must be in [0, 1], got {self.error_scale}")
        if self.train_mode not in TRAIN_MODES:
            raise ValueError(f"init_joints.train_mode must be one of {', '.join(TRAIN_MODES)}, got {self.train_mode!r}")
        if self.train_mode == "kfold" and self.folds < 2:
            raise ValueError(f"init_joints.folds must be >= 2 for kfold, got {self.folds}")


@dataclass(frozen=True)
class NoiseModel:
    """AR(1) noise per joint and axis: sigma (21,3) stationary std (m), rho (21,3) lag-1
    autocorrelation per frame (in [0, 1)); the wrist row is 0."""

    sigma: np.ndarray
    rho: np.ndarray


def predict_segment(model: torch.nn.Module, dataset: WindowDataset, i: int, chunk_frames: int = 512) -> np.ndarray:
    """The initializer's joints (T,21,3) float32 (wrist frame, metres) for every frame of
    segment ``i`` of ``dataset`` (a dataset with the cube; its items' ``betas``, when it gives
    them, are the network's shape input), ``chunk_frames`` at a time, on the model's device."""
    n = int(dataset.sequences["frames"].iloc[i])
    out = []
    model.eval()
    dev = next(model.parameters()).device
    with torch.no_grad():
        for start in range(0, n, chunk_frames):
            item = dataset.segment_item(i, start, min(chunk_frames, n - start))
            x = [item[k][None].to(dev) for k in ("traj", "cube", "cube_valid")]
            betas = item["betas"][None].to(dev) if "betas" in item else None
            out.append(model(*x, betas)[0].cpu().numpy())
    return np.concatenate(out).astype(np.float32)


def ground_truth(dataset: WindowDataset, i: int) -> np.ndarray:
    """Ground-truth joints (T,21,3) float32 of segment ``i`` (wrist frame)."""
    return dataset.segment_item(i)["joints"].numpy()


def residual_moments(residuals: list[np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """Mean square (21,3) and lag-1 autocorrelation (21,3) of residuals, a list of (T,21,3)
    arrays (one per segment; lags never cross segments). Zero-mean model: the mean is not
    subtracted, so a constant offset counts as perfectly correlated error."""
    sq = sum(np.square(r, dtype=np.float64).sum(0) for r in residuals)
    n = sum(len(r) for r in residuals)
    lag = sum((r[1:].astype(np.float64) * r[:-1]).sum(0) for r in residuals)
    lag_sq = sum(np.square(r[:-1], dtype=np.float64).sum(0) for r in residuals)
    mean_sq = sq / max(n, 1)
    rho = np.divide(lag, lag_sq, out=np.zeros_like(lag), where=lag_sq > 0)
    return mean_sq, rho


def calibrate_noise(train_residuals: list[np.ndarray], val_residuals: list[np.ndarray],
                    max_rho: float = 0.995) -> NoiseModel:
    """Isotropic noise per joint that brings the train residuals' mean square up to the val
    residuals': sigma_j^2 = max(ms_val_j - ms_train_j, 0) with ms_j the mean square over the
    joint's 3 axes (pooled: clipping each axis at 0 separately would bias the total up);
    rho_j = the val residuals' lag-1 autocorrelation (pooled over the axes) clipped to
    [0, max_rho]. Residuals: lists of (T,21,3), metres. Returns (21,3) arrays."""
    ms_train, _ = residual_moments(train_residuals)
    ms_val, _ = residual_moments(val_residuals)
    lag = sum((r[1:].astype(np.float64) * r[:-1]).sum((0, 2)) for r in val_residuals)
    lag_sq = sum(np.square(r[:-1], dtype=np.float64).sum((0, 2)) for r in val_residuals)
    rho = np.divide(lag, lag_sq, out=np.zeros_like(lag), where=lag_sq > 0)
    sigma = np.sqrt(np.maximum(ms_val.mean(-1) - ms_train.mean(-1), 0.0))
    sigma[0] = 0.0
    return NoiseModel(sigma=np.repeat(sigma[:, None], 3, 1), rho=np.repeat(np.clip(rho, 0.0, max_rho)[:, None], 3, 1))


def ar1_noise(noise: NoiseModel, frames: int, rng: np.random.Generator) -> np.ndarray:
    """A stationary AR(1) sequence (frames,21,3): x_0 ~ N(0, sigma^2),
    x_t = rho x_{t-1} + sqrt(1 - rho^2) sigma e_t, e_t ~ N(0, 1)."""
    e = rng.standard_normal((frames,) + noise.sigma.shape)
    out = np.empty_like(e)
    out[0] = noise.sigma * e[0]
    gain = np.sqrt(1.0 - noise.rho ** 2) * noise.sigma
    for t in range(1, frames):
        out[t] = noise.rho * out[t - 1] + gain * e[t]
    return out


def kfold_groups(objects: list[str], folds: int, seed: int) -> list[tuple[str, ...]]:
    """``objects`` dealt into ``folds`` groups in a seeded random order (each sorted)."""
    if folds > len(objects):
        raise ValueError(f"init_joints.folds = {folds} exceeds the {len(objects)} train objects")
    order = np.random.default_rng(seed).permutation(sorted(objects))
    return [tuple(sorted(str(o) for o in order[f::folds])) for f in range(folds)]


def mpjpe_mm(pred: list[np.ndarray], gt: list[np.ndarray]) -> float:
    """Mean joint error (mm) over the 21 joints and every frame of (T,21,3) pairs."""
    total = sum(float(np.linalg.norm(p.astype(np.float64) - g, axis=-1).sum()) for p, g in zip(pred, gt))
    count = sum(p.shape[0] * p.shape[1] for p in pred)
    return 1000.0 * total / max(count, 1)


def write_init_joints(frames_dir: str | Path, out_dir: str | Path, dataset: WindowDataset,
                      joints: dict[str, np.ndarray], params: dict) -> int:
    """Write ``joints`` (sequence name -> (T,21,3)) for every segment of ``dataset`` into
    ``out_dir`` with the frames cache's partition paths and row groups; returns rows."""
    seqs = dataset.sequences
    rows = 0
    for file, group in seqs.groupby("file", sort=True):
        tables = []
        for _, seq in group.sort_values("row_group").iterrows():
            frame = read_row_group(Path(frames_dir) / file, int(seq["row_group"]), ["sequence", "frame"])
            tables.append(init_joints_table(frame.column("sequence"), frame.column("frame"), joints[seq["sequence"]]))
        expected = int(group["row_group"].max()) + 1
        if expected != len(tables):
            raise ValueError(f"{file}: the dataset lacks some of its segments; write every segment of a file")
        rows += write_row_groups(Path(out_dir) / file, tables, "init_joints", params)
    return rows


def scale_error(pred: np.ndarray, gt: np.ndarray, scale: float) -> np.ndarray:
    """``gt + scale * (pred - gt)``: joints (T,21,3) whose error has the initializer's very
    shape (direction, joint, time course) at ``scale`` times its size, float32 (metres)."""
    return (gt.astype(np.float64) + scale * (pred.astype(np.float64) - gt)).astype(np.float32)


def add_noise(joints: dict[str, np.ndarray], noise: NoiseModel, seed: int) -> dict[str, np.ndarray]:
    """Each segment's joints plus its own AR(1) noise draw (seeded by segment name), float32."""
    return {name: (j + ar1_noise(noise, len(j), sequence_seed(seed, name))).astype(np.float32)
            for name, j in joints.items()}
