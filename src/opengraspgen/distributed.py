"""Data-parallel training with torch.distributed, the same code path for 1 or N processes.

Run a training stage under `torchrun --nproc_per_node=N python -m stages.train_generator ...`:
torchrun sets WORLD_SIZE/RANK, `setup` joins the process group (gloo on CPU, nccl on GPU), and
the model is wrapped in DistributedDataParallel.

Batch semantics: `batch_objects` in params.yaml is the GLOBAL batch. Each step every rank builds
only its slice of the batch (items rank, rank + N, ...), with per-item seeds derived from (seed,
step, item), and DDP averages the gradients; so N processes compute the same update as one
process with the whole batch (up to float summation order). The learning rate is therefore per
global batch and is NOT scaled by the process count (the official code's lr is per GPU because its
batch is per GPU). Only rank 0 writes outputs.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from typing import Literal

import torch
import torch.distributed as dist


@dataclass(frozen=True)
class Dist:
    rank: int
    world: int
    device: torch.device

    @property
    def main(self) -> bool:
        return self.rank == 0

    def items(self, n: int) -> list[int]:
        """This rank's share of n batch items."""
        if n % self.world:
            raise ValueError(
                f"the batch ({n} objects) must divide by the number of processes ({self.world})"
            )
        return list(range(self.rank, n, self.world))


Device = Literal["cpu", "cuda", "auto"]  # params' `device`: auto = cuda when available, else cpu


def resolve_device(device: Device | str) -> torch.device:
    """params' `device`: cpu | cuda | auto (cuda when available, else cpu)."""
    if device == "auto":
        device = "cuda" if torch.cuda.is_available() else "cpu"
    return torch.device(device)


def setup(device: Device | str = "cpu") -> Dist:
    world = int(os.environ.get("WORLD_SIZE", "1"))
    rank = int(os.environ.get("RANK", "0"))
    dev = resolve_device(device)
    if dev.type == "cuda" and world > 1:
        dev = torch.device("cuda", int(os.environ.get("LOCAL_RANK", "0")))
        torch.cuda.set_device(dev)
    if world > 1 and not dist.is_initialized():
        dist.init_process_group("nccl" if dev.type == "cuda" else "gloo")
    return Dist(rank, world, dev)


def wrap(model: torch.nn.Module, d: Dist) -> torch.nn.Module:
    if d.world == 1:
        return model
    ids = [d.device.index] if d.device.type == "cuda" else None
    return torch.nn.parallel.DistributedDataParallel(model, device_ids=ids)


def mean_across(value: float, d: Dist) -> float:
    if d.world == 1:
        return value
    t = torch.tensor([value], dtype=torch.float64)
    dist.all_reduce(t)
    return float(t.item()) / d.world


def barrier(d: Dist) -> None:
    if d.world > 1:
        dist.barrier()


def teardown(d: Dist) -> None:
    if d.world > 1 and dist.is_initialized():
        dist.destroy_process_group()
