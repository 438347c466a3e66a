"""Small training utilities shared by the generator and discriminator loops."""

from __future__ import annotations

import copy
import dataclasses
import math
from typing import Literal

import numpy as np
import torch

from opengraspgen import distributed as ddp
from opengraspgen.io import replace_dir
from opengraspgen.model.checkpoint import (
    CHECKPOINT_FILES,
    CheckpointInfo,
    checkpoint_owner,
    save_checkpoint,
)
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


Precision = Literal["float32", "bf16"]


def autocast(device: torch.device, precision: Precision):
    """The training loss's precision: "bf16" runs the forward pass and the loss under bfloat16
    autocast (matrix products and convolutions in bf16); the weights, their gradients and the
    optimiser stay float32 (mixed precision, Micikevicius et al. 2018). "float32" is a no-op."""
    return torch.autocast(device.type, dtype=torch.bfloat16, enabled=precision == "bf16")


def native_bf16(device: torch.device) -> bool:
    """Whether `device` computes bf16 natively (a CUDA GPU that supports it; a CPU with
    AVX512-BF16 or AMX). Elsewhere bf16 is emulated: measured 10x SLOWER than float32 for a
    generator step (docs/learning.md)."""
    if device.type == "cuda":
        return torch.cuda.is_bf16_supported()
    try:
        return bool(torch.ops.mkldnn._is_mkldnn_bf16_supported())
    except (AttributeError, RuntimeError):
        return False


class EMA:
    """An exponential moving average of a model's weights: the weights sampling uses (the DDPM
    practice since Ho et al. 2020). After optimiser step n (0-based) every weight moves towards the
    trained one by 1 - min(decay, (1 + n) / (10 + n)): the warm-up keeps the random initial
    weights from dominating the early average. It caps the decay until n ~ 9 / (1 - decay), so
    decay 0.999 (an average over ~1000 steps) takes effect only at step ~9000; at step 6000 the
    decay is 0.9985 (~670 steps). Build it from the bare model, before any DDP wrapping."""

    def __init__(self, model: torch.nn.Module, decay: float):
        if not 0 < decay < 1:
            raise ValueError(f"EMA decay must be in (0, 1), got {decay}")
        self.decay = decay
        self.model = copy.deepcopy(model).eval().requires_grad_(False)

    @torch.no_grad()
    def update(self, model: torch.nn.Module, step: int) -> None:
        w = 1.0 - min(self.decay, (1 + step) / (10 + step))
        for e, p in zip(self.model.parameters(), model.parameters(), strict=True):
            e.lerp_(p.detach(), w)
        for e, b in zip(self.model.buffers(), model.buffers(), strict=True):
            e.copy_(b)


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
    leaves the process group. Returns whether this rank reports (rank 0). The checkpoint folder is
    replaced whole (`io.replace_dir`): until the new checkpoint is complete, the old one is kept."""
    if d.main:
        info = dataclasses.replace(
            info, libraries=library_versions(MODEL_LIBRARIES)
        )  # what trained these weights
        owner = checkpoint_owner(kind, info.variant)
        with replace_dir(out_dir, owner, CHECKPOINT_FILES) as staging:
            save_checkpoint(staging, kind, model, model_config, info)
        write_csv(plots_dir / "loss.csv", loss_rows)
        write_csv(plots_dir / "val.csv", val_rows)
    ddp.barrier(d)
    ddp.teardown(d)
    return d.main
