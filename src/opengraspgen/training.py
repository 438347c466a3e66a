"""Small training utilities shared by the generator and discriminator loops."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import torch

from opengraspgen import distributed as ddp
from opengraspgen.model.checkpoint import CheckpointInfo, save_checkpoint
from opengraspgen.plots import write_csv
from opengraspgen.provenance import MODEL_LIBRARIES, library_versions


def cosine_lr(step: int, lr: float, steps: int, warmup_steps: int, final_fraction: float) -> float:
    """Linear warm-up over `warmup_steps`, then cosine decay from lr to final_fraction * lr."""
    if step < warmup_steps:
        return lr * (step + 1) / warmup_steps
    frac = (step - warmup_steps) / max(1, steps - warmup_steps)
    lo = lr * final_fraction
    return lo + 0.5 * (lr - lo) * (1 + math.cos(math.pi * min(1.0, frac)))


def due(step: int, every: int, steps: int) -> bool:
    """True after every `every`-th step (0-based `step`) and after the last one."""
    return (step + 1) % every == 0 or step + 1 == steps


def optimizer_step(opt, loss, parameters, grad_clip: float) -> None:
    """zero_grad, backward, optional global-norm clipping (grad_clip > 0), step."""
    opt.zero_grad(set_to_none=True)
    loss.backward()
    if grad_clip > 0:
        torch.nn.utils.clip_grad_norm_(parameters, grad_clip)
    opt.step()


class LossCurve:
    """Running-mean loss rows {step, loss, lr} every `every` steps (the loss.csv DVC plot)."""

    def __init__(self, every: int, steps: int):
        self.every, self.steps = every, steps
        self.rows: list[dict] = []
        self._running: list[float] = []

    def add(self, step: int, loss: float, lr: float) -> dict | None:
        """Record one step's loss; returns the new row when one is due."""
        self._running.append(loss)
        if not due(step, self.every, self.steps):
            return None
        self.rows.append(
            {"step": step + 1, "loss": round(float(np.mean(self._running)), 6), "lr": round(lr, 8)}
        )
        self._running = []
        return self.rows[-1]


def finish(
    d, out_dir, kind: str, model, model_config, info: CheckpointInfo, plots_dir, loss_rows, val_rows
) -> bool:
    """End of a training stage: rank 0 writes the checkpoint and the curves; every rank waits and
    leaves the process group. Returns whether this rank reports (rank 0)."""
    if d.main:
        info = dataclasses.replace(
            info, libraries=library_versions(MODEL_LIBRARIES)
        )  # what trained these weights
        save_checkpoint(out_dir, kind, model, model_config, info)
        write_csv(plots_dir / "loss.csv", loss_rows)
        write_csv(plots_dir / "val.csv", val_rows)
    ddp.barrier(d)
    ddp.teardown(d)
    return d.main
