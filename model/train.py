"""The seeded, resumable training loop shared by ``train_init`` and ``train_disp``.

Adam + CosineAnnealingWarmRestarts (stepped once per epoch, so T_0 counts epochs), a
DataLoader shuffled by its own seeded generator, DVCLive metrics per epoch (step = epoch
index), tqdm progress, and after every epoch an atomically written checkpoint holding the
model, optimizer, scheduler, every RNG state the loop draws from, the epoch and the metric
history. A run killed after epoch k and started again with the same arguments continues
from epoch k+1 and reaches bit-identical weights to an uninterrupted run.
"""

from __future__ import annotations

import copy

import dataclasses
import hashlib
import logging
import random
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import numpy as np
import torch
from torch import nn
from torch.utils.data import DataLoader, Dataset
from tqdm import tqdm

from model.model_io import torch_bytes
from pipeline.atomic import atomic_write_bytes
from pipeline.errors import UserError

log = logging.getLogger("model.train")

LossFn = Callable[[nn.Module, dict], torch.Tensor]


class CheckpointError(UserError, ValueError):
    """A checkpoint that cannot be read."""


@dataclass(frozen=True)
class TrainConfig:
    """Training settings (published: lr 5e-4, T_0 50, eta_min 5e-5, 500 epochs, batch 16,
    seed 0). ``epochs`` may grow between a run and its resumption; the rest must match."""

    epochs: int
    batch_size: int = 16
    lr: float = 5e-4
    t0: int = 50
    eta_min: float = 5e-5
    seed: int = 0
    num_workers: int = 0
    device: str = "cpu"
    select_best: bool = False   # return the weights with the lowest val/loss, the untrained start included


@dataclass
class TrainResult:
    """model (trained, eval mode), history: one dict of metrics per epoch; best_epoch: with
    ``select_best``, the epoch whose weights were kept (-1: the start). The caller saves the
    model with what it was trained on (:func:`model.model_io.save_model`)."""

    model: nn.Module
    history: list[dict]
    best_epoch: int | None = None


def seed_everything(seed: int) -> None:
    """Seed python, numpy and torch (call before building the model, so its initial weights
    are seeded too)."""
    random.seed(seed)
    np.random.seed(seed)
    torch.manual_seed(seed)


def _rng_state(loader_generator: torch.Generator) -> dict:
    """Every RNG the loop draws from, in types torch.load(weights_only=True) accepts."""
    np_state = np.random.get_state()
    state = {
        "python": random.getstate(),
        "numpy": {"name": np_state[0], "keys": np_state[1].tolist(), "pos": int(np_state[2]),
                  "has_gauss": int(np_state[3]), "gauss": float(np_state[4])},
        "torch": torch.get_rng_state(),
        "loader": loader_generator.get_state(),
    }
    if torch.cuda.is_available():
        state["cuda"] = torch.cuda.get_rng_state_all()
    return state


def _set_rng_state(state: dict, loader_generator: torch.Generator) -> None:
    random.setstate(state["python"])
    n = state["numpy"]
    np.random.set_state((n["name"], np.asarray(n["keys"], dtype=np.uint32), n["pos"], n["has_gauss"], n["gauss"]))
    torch.set_rng_state(state["torch"])
    loader_generator.set_state(state["loader"])
    if "cuda" in state and torch.cuda.is_available():
        torch.cuda.set_rng_state_all(state["cuda"])


def _to_device(batch: dict, device: torch.device) -> dict:
    return {k: v.to(device) if isinstance(v, torch.Tensor) else v for k, v in batch.items()}


def code_fingerprint(root: Path = Path(__file__).resolve().parents[1]) -> str:
    """sha256 of every .py file of the library and the model packages (``pipeline/``,
    ``model/`` under ``root``), path and bytes: a checkpoint written by other code is never
    resumed (DVC re-runs a training stage after a change to the code it imports; resuming the
    old run's finished checkpoint would hand back weights of the old code)."""
    digest = hashlib.sha256()
    for path in sorted(p for pkg in ("pipeline", "model") for p in (root / pkg).rglob("*.py")):
        digest.update(path.relative_to(root).as_posix().encode() + b"\0" + path.read_bytes() + b"\0")
    return digest.hexdigest()


def _resume_key(config: TrainConfig, model: nn.Module, data_tag: str | None = None) -> dict:
    """What must match for a checkpoint to be resumed: everything but the epoch count, the
    code (:func:`code_fingerprint`) and the caller's fingerprint of the training data, when given."""
    settings = dataclasses.asdict(config)
    settings.pop("epochs")
    return {"train": settings, "kind": type(model).__name__, "model": model.config, "data": data_tag,
            "code": code_fingerprint()}


def _load_checkpoint(path: Path) -> dict:
    try:
        return torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:  # corrupt or foreign file
        raise CheckpointError(f"{path}: unreadable checkpoint ({type(exc).__name__}: {exc}); delete it to start over") from None


def _mean_loss(model: nn.Module, loader: DataLoader, loss_fn: LossFn, device: torch.device) -> float:
    model.eval()
    total, count = 0.0, 0
    with torch.no_grad():
        for batch in loader:
            batch = _to_device(batch, device)
            size = next(v for v in batch.values() if isinstance(v, torch.Tensor)).shape[0]
            total += float(loss_fn(model, batch)) * size
            count += size
    model.train()
    return total / max(count, 1)


def train(model: nn.Module, dataset: Dataset, loss_fn: LossFn, config: TrainConfig, out_dir: str | Path,
          *, val_dataset: Dataset | None = None, live_dir: str | Path | None = None,
          progress: bool = True, data_tag: str | None = None) -> TrainResult:
    """Train ``model`` (built after :func:`seed_everything`) on ``dataset`` (items: dicts of
    tensors, collated by stacking) minimizing ``loss_fn(model, batch)``.

    Writes ``out_dir/checkpoint.pt`` after every epoch; DVCLive logs ``train/loss`` (mean
    over the epoch's batches), ``val/loss`` (when ``val_dataset`` is given) and ``lr`` to
    ``live_dir`` (default ``out_dir/live``). An existing checkpoint with the same settings
    is resumed; one with different settings or code is set aside (logged) and training starts
    over. ``data_tag`` (e.g. a hash of the cache files) is part of those settings, so a checkpoint
    of other data is never resumed.
    """
    out_dir = Path(out_dir)
    live_dir = Path(live_dir) if live_dir is not None else out_dir / "live"
    ckpt_path = out_dir / "checkpoint.pt"
    device = torch.device(config.device)
    model.to(device).train()
    optimizer = torch.optim.Adam(model.parameters(), lr=config.lr)
    scheduler = torch.optim.lr_scheduler.CosineAnnealingWarmRestarts(optimizer, T_0=config.t0, eta_min=config.eta_min)
    generator = torch.Generator().manual_seed(config.seed)
    loader = DataLoader(dataset, batch_size=config.batch_size, shuffle=True, generator=generator,
                        num_workers=config.num_workers)
    val_loader = None
    if val_dataset is not None:
        val_loader = DataLoader(val_dataset, batch_size=config.batch_size, shuffle=False,
                                generator=torch.Generator().manual_seed(config.seed),
                                num_workers=config.num_workers)
    key = _resume_key(config, model, data_tag)
    start, history = 0, []
    best = None  # (val loss, epoch, state dict) of the best weights so far when select_best
    if ckpt_path.is_file():
        ckpt = _load_checkpoint(ckpt_path)
        if ckpt.get("key") == key:
            model.load_state_dict(ckpt["model"])
            optimizer.load_state_dict(ckpt["optimizer"])
            scheduler.load_state_dict(ckpt["scheduler"])
            _set_rng_state(ckpt["rng"], generator)
            start, history = ckpt["epoch"] + 1, list(ckpt["history"])
            best = ckpt.get("best")
            log.info("resuming %s after epoch %d", ckpt_path, ckpt["epoch"])
        else:
            log.warning("%s was written with other settings; starting over", ckpt_path)
            ckpt_path.replace(ckpt_path.with_suffix(".stale.pt"))

    if config.select_best and val_loader is not None and best is None:
        # the starting weights are a candidate too: training must beat them on unseen data
        best = (_mean_loss(model, val_loader, loss_fn, device), -1, copy.deepcopy(model.state_dict()))

    from dvclive import Live  # imported here: dvclive is slow to import and only training needs it

    with Live(str(live_dir), resume=start > 0, dvcyaml=False, save_dvc_exp=False) as live:
        # epochs checkpointed but not yet logged (killed between the two) are logged now
        logged = live.summary.get("step", -1) if start > 0 else -1
        live.step = min(logged + 1, start)
        for epoch in range(live.step, start):
            _log_epoch(live, history[epoch])
        epochs = tqdm(range(start, config.epochs), desc=f"train {type(model).__name__}", unit="epoch",
                      disable=not progress, initial=start, total=config.epochs)
        for epoch in epochs:
            began = time.perf_counter()
            total, batches = 0.0, 0
            for batch in tqdm(loader, desc=f"epoch {epoch}", unit="batch", leave=False, disable=not progress):
                batch = _to_device(batch, device)
                optimizer.zero_grad(set_to_none=True)
                loss = loss_fn(model, batch)
                loss.backward()
                optimizer.step()
                total += float(loss.detach())
                batches += 1
            metrics = {"epoch": epoch, "train/loss": total / max(batches, 1), "lr": scheduler.get_last_lr()[0]}
            scheduler.step()
            if val_loader is not None:
                metrics["val/loss"] = _mean_loss(model, val_loader, loss_fn, device)
                if config.select_best and metrics["val/loss"] < best[0]:
                    best = (metrics["val/loss"], epoch, copy.deepcopy(model.state_dict()))
            history.append(metrics)
            _save_checkpoint(ckpt_path, model, optimizer, scheduler, generator, epoch, history, key, best)
            _log_epoch(live, metrics)
            epochs.set_postfix(loss=f"{metrics['train/loss']:.3g}")
            log.info("epoch %d: %s (%.1f s)", epoch,
                     ", ".join(f"{k} {v:.4g}" for k, v in metrics.items() if k != "epoch"),
                     time.perf_counter() - began)
    if best is not None:
        model.load_state_dict(best[2])
        log.info("kept the weights of %s (val/loss %.4g)", "the start" if best[1] < 0 else f"epoch {best[1]}", best[0])
    model.eval()
    return TrainResult(model, history, None if best is None else best[1])


def _log_epoch(live, metrics: dict) -> None:
    for name, value in metrics.items():
        if name != "epoch":
            live.log_metric(name, value)
    live.next_step()


def _save_checkpoint(path: Path, model: nn.Module, optimizer, scheduler, generator: torch.Generator,
                     epoch: int, history: list[dict], key: dict, best=None) -> None:
    record = {"epoch": epoch, "model": model.state_dict(), "optimizer": optimizer.state_dict(),
              "scheduler": scheduler.state_dict(), "rng": _rng_state(generator), "history": history, "key": key,
              "best": best}
    atomic_write_bytes(path, torch_bytes(record))
