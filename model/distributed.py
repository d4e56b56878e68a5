"""Data-parallel training over several processes (torchrun): the process group, and which
samples each rank trains on.

``torchrun --nproc_per_node N -m stages.train_disp`` starts N copies of a training stage with
WORLD_SIZE, RANK and LOCAL_RANK set; :func:`model.train.train` sees them (:func:`env_world`),
joins the process group (gloo on the CPU, nccl on CUDA, one GPU per local rank) and wraps the
network in DistributedDataParallel. Without them (a plain run) nothing here is used.

The batches are the single-process run's: every rank draws the same shuffled order from the
same seeded generator, and each global batch of ``batch_size`` windows is cut into WORLD_SIZE
contiguous shards, rank r taking shard r (:class:`ShardedBatchSampler`). Scaling each rank's
mean loss by ``WORLD_SIZE * shard / batch`` (:func:`shard_weight`) makes the gradient DDP
averages equal the single-process batch mean's, so N processes reach the weights one process
reaches (up to float rounding; dropout masks are drawn per rank, so they differ). (torch's
DistributedSampler draws its own permutation and deals the samples out round-robin: the same
seed would give other batches and another model than the single-process run.)
"""

from __future__ import annotations

import atexit
import os
from dataclasses import dataclass
from typing import Iterator

import torch
import torch.distributed as dist
from torch.utils.data import Sampler


@dataclass(frozen=True)
class World:
    """This process's place among the training processes: rank (global), size, local_rank
    (its GPU on its node)."""

    rank: int = 0
    size: int = 1
    local_rank: int = 0

    @property
    def distributed(self) -> bool:
        return self.size > 1

    @property
    def main(self) -> bool:
        """Rank 0: the one process that writes checkpoints, logs and the model file."""
        return self.rank == 0


def env_world() -> World:
    """The world of the process group when one is initialized, else torchrun's variables
    (WORLD_SIZE, RANK, LOCAL_RANK); a single process without them."""
    if dist.is_available() and dist.is_initialized():
        return World(dist.get_rank(), dist.get_world_size(), int(os.environ.get("LOCAL_RANK", 0)))
    env = os.environ
    return World(int(env.get("RANK", 0)), int(env.get("WORLD_SIZE", 1)), int(env.get("LOCAL_RANK", 0)))


def main_process() -> bool:
    """Whether this process writes the outputs (the single process, or rank 0)."""
    return env_world().main


def join(world: World, device: torch.device) -> torch.device:
    """Join the default process group (unless already in one: a caller that set it up
    itself) with gloo on the CPU or nccl on CUDA, and return this rank's device
    (cuda:LOCAL_RANK on CUDA)."""
    if device.type == "cuda":
        device = torch.device("cuda", world.local_rank)
        torch.cuda.set_device(device)
    if not dist.is_initialized():
        dist.init_process_group("nccl" if device.type == "cuda" else "gloo")
        atexit.register(dist.destroy_process_group)
    return device


def shard_bounds(batch: int, size: int) -> list[int]:
    """The cut points of a batch of ``batch`` samples into ``size`` contiguous shards
    (shard r is ``[b[r], b[r+1])``, sizes differ by at most one)."""
    return [batch * r // size for r in range(size + 1)]


def shard_weight(batch: int, world: World) -> float:
    """What this rank's mean loss over its shard of a ``batch``-sample global batch is
    multiplied by, so DDP's gradient average is the global batch mean's: size * shard / batch
    (0 for an empty shard, which trains on a stand-in sample so every rank steps)."""
    b = shard_bounds(batch, world.size)
    return world.size * (b[world.rank + 1] - b[world.rank]) / batch


class ShardedBatchSampler(Sampler[list[int]]):
    """This rank's shard of each batch of ``batches`` (a batch sampler over the whole
    dataset, the same on every rank); an empty shard is the batch's first sample, to be
    weighted 0 (:func:`shard_weight`)."""

    def __init__(self, batches: Sampler[list[int]], world: World) -> None:
        self.batches, self.world = batches, world

    def __len__(self) -> int:
        return len(self.batches)

    def __iter__(self) -> Iterator[list[int]]:
        for batch in self.batches:
            b = shard_bounds(len(batch), self.world.size)
            yield batch[b[self.world.rank]: b[self.world.rank + 1]] or batch[:1]


def all_sum(values: list[float], device: torch.device) -> list[float]:
    """``values`` summed over the ranks (float64)."""
    t = torch.tensor(values, dtype=torch.float64, device=device)
    dist.all_reduce(t)
    return t.tolist()
