"""The seeded, resumable training loop shared by ``train_init`` and ``train_disp``.

Adam + CosineAnnealingWarmRestarts (stepped once per epoch, so T_0 counts epochs), a
DataLoader shuffled by its own seeded generator, DVCLive metrics per epoch (step = epoch
index), tqdm progress, and after every epoch an atomically written checkpoint holding the
model, optimizer, scheduler, every RNG state the loop draws from, the epoch and the metric
history. A run killed after epoch k and started again with the same arguments continues
from epoch k+1 and reaches bit-identical weights to an uninterrupted run.

Under torchrun (WORLD_SIZE > 1) the same loop runs data-parallel (:mod:`model.distributed`):
DistributedDataParallel, each rank a shard of every single-process batch, the losses summed
over the ranks; rank 0 alone writes the checkpoint and the DVCLive logs. A single process
runs exactly the loop it ran before.
"""

from __future__ import annotations

import contextlib
import copy
import dataclasses
import hashlib
import inspect
import logging
import random
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import numpy as np
import torch
from torch import nn
from torch.nn.parallel import DistributedDataParallel
from torch.utils.data import BatchSampler, DataLoader, Dataset, RandomSampler
from tqdm import tqdm

from model import distributed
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


# The keys of an epoch's record in the history, as the loop in :func:`train` writes them.
EPOCH_KEYS = ("epoch", "train/loss", "lr", "val/loss")


def _resumed_history(history: list[dict]) -> list[dict]:
    """A checkpoint's history rebuilt on the loop's own key objects (the literals of this
    module are one object each). Pickle writes equal strings once only when they are one
    object, so a record holding the history as read back (new string objects) would pickle
    to other bytes, and DVC see another model file, than an uninterrupted run's."""
    keys = {k: k for k in EPOCH_KEYS}
    return [{keys.get(k, k): v for k, v in epoch.items()} for epoch in history]


def _load_checkpoint(path: Path) -> dict:
    try:
        return torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:  # corrupt or foreign file
        raise CheckpointError(f"{path}: unreadable checkpoint ({type(exc).__name__}: {exc}); delete it to start over") from None


def _mean_loss(model: nn.Module, loader: DataLoader, loss_fn: LossFn, device: torch.device,
               world: distributed.World = distributed.World()) -> float:
    """The mean of the batch losses weighted by batch size; over the ranks' shards (a
    :func:`_val_loader` each) when ``world`` is distributed."""
    model.eval()
    total, count = 0.0, 0
    with torch.no_grad():
        for batch in loader:
            batch = _to_device(batch, device)
            size = next(v for v in batch.values() if isinstance(v, torch.Tensor)).shape[0]
            total += float(loss_fn(model, batch)) * size
            count += size
    model.train()
    if world.distributed:
        total, count = distributed.all_sum([total, count], device)
    return total / max(count, 1)


def _ddp(model: nn.Module, device: torch.device) -> DistributedDataParallel:
    """``model`` wrapped for data-parallel training: find_unused_parameters because some
    configurations never use some parameters (the displacement net without its sensor);
    the buffers (constants: encodings, templates) are not re-sent every step."""
    sync = "forward_sync_buffers" if "forward_sync_buffers" in inspect.signature(DistributedDataParallel).parameters \
        else "broadcast_buffers"
    return DistributedDataParallel(model, device_ids=[device.index] if device.type == "cuda" else None,
                                   find_unused_parameters=True, **{sync: False})


def _train_loader(dataset: Dataset, config: TrainConfig, generator: torch.Generator,
                  world: distributed.World) -> DataLoader:
    """The shuffled batches; under DDP this rank's shards of the very batches the single
    process draws (the same generator, the same draws: :class:`model.distributed.ShardedBatchSampler`)."""
    if not world.distributed:
        return DataLoader(dataset, batch_size=config.batch_size, shuffle=True, generator=generator,
                          num_workers=config.num_workers)
    batches = BatchSampler(RandomSampler(dataset, generator=generator), config.batch_size, drop_last=False)
    return DataLoader(dataset, batch_sampler=distributed.ShardedBatchSampler(batches, world), generator=generator,
                      num_workers=config.num_workers)


def _val_loader(dataset: Dataset, config: TrainConfig, world: distributed.World) -> DataLoader:
    generator = torch.Generator().manual_seed(config.seed)
    if not world.distributed:
        return DataLoader(dataset, batch_size=config.batch_size, shuffle=False, generator=generator,
                          num_workers=config.num_workers)
    b = distributed.shard_bounds(len(dataset), world.size)  # this rank's contiguous part of the val set
    part = torch.utils.data.Subset(dataset, range(b[world.rank], b[world.rank + 1]))
    return DataLoader(part, batch_size=config.batch_size, shuffle=False, generator=generator,
                      num_workers=config.num_workers)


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
    of other data is never resumed. Under torchrun: data-parallel (module docstring). The
    returned model is on the CPU.
    """
    out_dir = Path(out_dir)
    live_dir = Path(live_dir) if live_dir is not None else out_dir / "live"
    ckpt_path = out_dir / "checkpoint.pt"
    device = torch.device(config.device)
    world = distributed.env_world()
    if world.distributed:
        device = distributed.join(world, device)
    model.to(device).train()
    optimizer = torch.optim.Adam(model.parameters(), lr=config.lr)
    scheduler = torch.optim.lr_scheduler.CosineAnnealingWarmRestarts(optimizer, T_0=config.t0, eta_min=config.eta_min)
    generator = torch.Generator().manual_seed(config.seed)
    loader = _train_loader(dataset, config, generator, world)
    val_loader = None if val_dataset is None else _val_loader(val_dataset, config, world)
    key = _resume_key(config, model, data_tag)
    start, history = 0, []
    best = None  # (val loss, epoch, state dict) of the best weights so far when select_best
    ckpt = None
    if world.main and ckpt_path.is_file():
        ckpt = _load_checkpoint(ckpt_path)
        if ckpt.get("key") != key:
            log.warning("%s was written with other settings; starting over", ckpt_path)
            ckpt_path.replace(ckpt_path.with_suffix(".stale.pt"))
            ckpt = None
    if world.distributed:  # rank 0's checkpoint (or none) on every rank: no shared disk needed
        shared = [ckpt]
        torch.distributed.broadcast_object_list(shared, src=0)
        ckpt = shared[0]
    if ckpt is not None:
        model.load_state_dict(ckpt["model"])
        optimizer.load_state_dict(ckpt["optimizer"])
        scheduler.load_state_dict(ckpt["scheduler"])
        ranks = ckpt.get("rank_rng")
        _set_rng_state(ranks[world.rank] if ranks and len(ranks) == world.size else ckpt["rng"], generator)
        start, history = ckpt["epoch"] + 1, _resumed_history(ckpt["history"])
        best = ckpt.get("best")
        log.info("resuming %s after epoch %d", ckpt_path, ckpt["epoch"])
    net = model if not world.distributed else _ddp(model, device)

    if config.select_best and val_loader is not None and best is None:
        # the starting weights are a candidate too: training must beat them on unseen data
        best = (_mean_loss(model, val_loader, loss_fn, device, world), -1, copy.deepcopy(model.state_dict()))

    from dvclive import Live  # imported here: dvclive is slow to import and only training needs it

    logs = Live(str(live_dir), resume=start > 0, dvcyaml=False, save_dvc_exp=False) if world.main \
        else contextlib.nullcontext()
    with logs as live:
        # epochs checkpointed but not yet logged (killed between the two) are logged now
        if live is not None:
            logged = live.summary.get("step", -1) if start > 0 else -1
            live.step = min(logged + 1, start)
            for epoch in range(live.step, start):
                _log_epoch(live, history[epoch])
        progress = progress and world.main
        epochs = tqdm(range(start, config.epochs), desc=f"train {type(model).__name__}", unit="epoch",
                      disable=not progress, initial=start, total=config.epochs)
        for epoch in epochs:
            began = time.perf_counter()
            total, batches = 0.0, 0
            for batch in tqdm(loader, desc=f"epoch {epoch}", unit="batch", leave=False, disable=not progress):
                batch = _to_device(batch, device)
                optimizer.zero_grad(set_to_none=True)
                loss = loss_fn(net, batch)
                if world.distributed:  # this shard's part of the global batch mean (model.distributed)
                    size = min(config.batch_size, len(dataset) - batches * config.batch_size)
                    weight = distributed.shard_weight(size, world)
                    (loss * weight).backward()
                    total += float(loss.detach()) * weight / world.size
                else:
                    loss.backward()
                    total += float(loss.detach())
                optimizer.step()
                batches += 1
            if world.distributed:
                total = distributed.all_sum([total], device)[0]
            metrics = {"epoch": epoch, "train/loss": total / max(batches, 1), "lr": scheduler.get_last_lr()[0]}
            scheduler.step()
            if val_loader is not None:
                metrics["val/loss"] = _mean_loss(model, val_loader, loss_fn, device, world)
                if config.select_best and metrics["val/loss"] < best[0]:
                    best = (metrics["val/loss"], epoch, copy.deepcopy(model.state_dict()))
            history.append(metrics)
            rank_rng = None
            if world.distributed:  # every rank's RNG states, so a resumed run draws what each rank would have
                rank_rng = [None] * world.size
                torch.distributed.all_gather_object(rank_rng, _rng_state(generator))
            if world.main:
                _save_checkpoint(ckpt_path, model, optimizer, scheduler, generator, epoch, history, key, best,
                                 rank_rng)
                _log_epoch(live, metrics)
            epochs.set_postfix(loss=f"{metrics['train/loss']:.3g}")
            log.info("epoch %d: %s (%.1f s)", epoch,
                     ", ".join(f"{k} {v:.4g}" for k, v in metrics.items() if k != "epoch"),
                     time.perf_counter() - began)
    if best is not None:
        model.load_state_dict(best[2])
        log.info("kept the weights of %s (val/loss %.4g)", "the start" if best[1] < 0 else f"epoch {best[1]}", best[0])
    model.eval().to("cpu")
    return TrainResult(model, history, None if best is None else best[1])


def _log_epoch(live, metrics: dict) -> None:
    for name, value in metrics.items():
        if name != "epoch":
            live.log_metric(name, value)
    live.next_step()


def _save_checkpoint(path: Path, model: nn.Module, optimizer, scheduler, generator: torch.Generator,
                     epoch: int, history: list[dict], key: dict, best=None, rank_rng: list | None = None) -> None:
    record = {"epoch": epoch, "model": model.state_dict(), "optimizer": optimizer.state_dict(),
              "scheduler": scheduler.state_dict(), "rng": _rng_state(generator), "history": history, "key": key,
              "best": best}
    if rank_rng is not None:
        record["rank_rng"] = rank_rng
    atomic_write_bytes(path, torch_bytes(record))
