"""The networks as inference runs them: the same weights, the work that does not change between
grasps or reverse steps done once.

`GraspGenerator.eps` (the training form) fuses [object, timestep, grasp] embeddings with one
Linear over their concatenation, per grasp and per step:

    fuse([o, tau(t), g(x)]) = W_o o + W_t tau(t) + W_g g(x) + b

At inference one cloud's G grasps share o, and a reverse step's G grasps share t, so

- `W_o o` is computed once per cloud (not G x T times),
- `W_t tau(t) + b`, the timestep MLP included, once per step (`step_bias`, T rows, computed
  when the predictor is built: it depends on the weights only),
- and only `W_g g(x)` and the layers after the fusion run per grasp.

That removes the timestep MLP (1.1 h^2 multiply-adds per grasp and step) and two thirds of the
fusion (2 h^2) from 12 h^2: a quarter of the reverse loop's arithmetic. The discriminator's
fusion is split the same way (its object half once per cloud). The results equal the training
form's up to float rounding (a sum in another order; `tests/test_reverse.py` holds them within
1e-4), and the random draws are the same, in the same order, as `GraspGenerator.sample`'s.
"""

from __future__ import annotations

import time
from collections.abc import Callable

import torch
from torch import nn
from torch.nn import functional as F

from opengraspgen.model.discriminator import GraspDiscriminator
from opengraspgen.model.generator import GraspGenerator, timestep_embedding


class ReverseLoop(nn.Module):
    """`GraspGenerator.sample` and `denoiser` with the per-cloud and per-step terms hoisted."""

    def __init__(self, g: GraspGenerator):
        super().__init__()
        self.g = g
        h = g.cfg.hidden
        W = g.fuse.weight.detach()
        self.W_obj, self.W_time, self.W_grasp = W[:, :h], W[:, h : 2 * h], W[:, 2 * h :]
        with torch.no_grad():
            t = torch.arange(g.num_steps, device=W.device)
            tau = g.time_mlp(timestep_embedding(t, g.cfg.time_embed_dim))
            self.step_bias = F.linear(tau, self.W_time, g.fuse.bias.detach())  # (T, h)

    def object_bias(self, obj: torch.Tensor) -> torch.Tensor:
        """(B, hidden) object features (`GraspGenerator.encode`) -> their fusion term W_o o."""
        return F.linear(obj, self.W_obj)

    def eps(self, x: torch.Tensor, bias: torch.Tensor) -> torch.Tensor:
        """Predicted noise (G, D) of grasps x (G, D), `bias` = W_o o + W_t tau(t) + b, (1 or G, h)."""
        f = F.linear(self.g.grasp_mlp(x), self.W_grasp) + bias
        return self.g.head(self.g.blocks(f))

    @torch.no_grad()
    def sample(
        self,
        obj: torch.Tensor,
        n: int,
        generator: torch.Generator | None = None,
        noise_scale: float = 1.0,
        on_step: Callable[[int, float], None] | None = None,
    ) -> torch.Tensor:
        """n grasp states of ONE object (obj: (1, hidden) features), as
        `GraspGenerator.sample(obj, zeros(n), generator, noise_scale)` draws them; `on_step(t,
        seconds)` after each reverse step (the per-phase profile of `make bench-infer`)."""
        g = self.g
        if not 0.0 <= noise_scale <= 1.0:
            raise ValueError(f"noise_scale must be in [0, 1], got {noise_scale}")
        x = torch.randn(
            (n, g.cfg.state_dim), generator=generator, device=obj.device, dtype=obj.dtype
        )
        ob = self.object_bias(obj)  # (1, h)
        for t in reversed(range(g.num_steps)):
            t0 = time.perf_counter()
            e = self.eps(x, ob + self.step_bias[t])
            x = torch.cat(
                [
                    g.sched_t.step(e[:, :3], t, x[:, :3], generator, noise_scale),
                    g.sched_r.step(e[:, 3:], t, x[:, 3:], generator, noise_scale),
                ],
                1,
            )
            if on_step is not None:
                on_step(t, time.perf_counter() - t0)
        return x


class Scorer(nn.Module):
    """`GraspDiscriminator.logits` of ONE cloud's grasps, the object half of its fusion once."""

    def __init__(self, d: GraspDiscriminator):
        super().__init__()
        self.d = d
        h = d.cfg.hidden
        W = d.fuse.weight.detach()
        self.W_obj, self.W_grasp, self.b = W[:, :h], W[:, h:], d.fuse.bias.detach()

    @torch.no_grad()
    def logits(self, emb: torch.Tensor, x: torch.Tensor) -> torch.Tensor:
        """(G,) logits of grasps x (G, 6) on the cloud whose encoder embedding is emb (1, D)."""
        d = self.d
        bias = F.linear(d.obj_proj(emb), self.W_obj, self.b)  # (1, h)
        f = F.linear(d.grasp_mlp(x), self.W_grasp) + bias
        return d.head(d.blocks(f))[:, 0]
