"""The networks as inference runs them: the same weights, the work that does not change between
grasps or reverse steps done once.

`GraspGenerator.eps` (the training form) fuses [object, timestep, grasp] embeddings with one
Linear over their concatenation, per grasp and per step:

    fuse([o, tau(t), g(x)]) = W_o o + W_t tau(t) + W_g g(x) + b

At inference one cloud's G grasps share o, and a reverse step's G grasps share t, so

- `W_o o` is computed once per cloud (not G x T times),
- `W_t tau(t) + b`, the timestep MLP included, once per step (`step_bias`, T rows, computed
  when the predictor is built: it depends on the weights only),
- and only `W_g g(x)` and the layers after the fusion run per grasp; the grasp MLP ends in a
  Linear (g(x) = L2 silu(L1 phi(x)) + b2) and W_g follows it with nothing between, so the two
  are one matrix, W_g L2 (`merged`), computed once.

That removes the timestep MLP (1.1 h^2 multiply-adds per grasp and step), two thirds of the
fusion (2 h^2) and one grasp-MLP layer (h^2) from 12 h^2: a third of the reverse loop's
arithmetic. The discriminator's fusion is split and merged the same way. The results equal the training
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
from opengraspgen.model.generator import GraspEmbedding, GraspGenerator, timestep_embedding
from opengraspgen.model.local_geometry import Context
from opengraspgen.model.schedule import NoiseSchedule


class MergedGraspEmbedding(nn.Module):
    """W @ GraspEmbedding(x) as one module: the embedding's last Linear and W merged."""

    def __init__(self, emb: GraspEmbedding, W: torch.Tensor):
        super().__init__()
        first, act, last = emb.mlp
        self.freqs, self.first, self.act = emb.freqs, first, act
        self.weight = (W @ last.weight).detach()  # (h_out, width)
        self.bias = (W @ last.bias).detach()

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        a = (x[:, :, None] * self.freqs).flatten(1)  # the Fourier features, as GraspEmbedding
        h = self.act(self.first(torch.cat([x, torch.sin(a), torch.cos(a)], 1)))
        return F.linear(h, self.weight, self.bias)


def fusion_thirds(fuse: nn.Linear, width: int) -> list[torch.Tensor]:
    """The fusion Linear's weight cut into its input blocks of `width` columns (one per
    embedding it concatenates: object, [timestep,] grasp[, local geometry])."""
    W = fuse.weight.detach()
    return [W[:, i : i + width] for i in range(0, W.shape[1], width)]


def local_term(
    block: nn.Module, W: torch.Tensor, near: torch.Tensor, x: torch.Tensor
) -> torch.Tensor:
    """The local geometry's part of a fusion, W @ block(cloud, x), for grasps x (G, D) on ONE
    thinned cloud `near` (1, M, 3)."""
    return F.linear(block(near.expand(len(x), -1, -1), x), W)


class ReverseLoop(nn.Module):
    """`GraspGenerator.sample` and `GraspGenerator.eps` with the per-cloud and per-step terms
    computed once."""

    def __init__(self, g: GraspGenerator):
        super().__init__()
        self.g = g
        self.W_obj, self.W_time, w_grasp, *w_local = fusion_thirds(g.fuse, g.cfg.hidden)
        self.W_local = w_local[0] if w_local else None  # the local geometry's part, if any
        with torch.no_grad():
            self.grasp = MergedGraspEmbedding(g.grasp_mlp, w_grasp)
            t = torch.arange(g.num_steps, device=w_grasp.device)
            tau = g.time_mlp(timestep_embedding(t, g.cfg.time_embed_dim))
            self.step_bias = F.linear(tau, self.W_time, g.fuse.bias.detach())  # (T, h)

    def object_bias(self, obj: torch.Tensor) -> torch.Tensor:
        """(B, hidden) object features (`GraspGenerator.encode`) -> their fusion term W_o o."""
        return F.linear(obj, self.W_obj)

    def eps(
        self, x: torch.Tensor, bias: torch.Tensor, near: torch.Tensor | None = None
    ) -> torch.Tensor:
        """Predicted noise (G, D) of grasps x (G, D), `bias` = W_o o + W_t tau(t) + b, (1 or G, h);
        `near` (1, M, 3): the thinned cloud, for a generator with local geometry."""
        h = self.grasp(x) + bias
        if self.W_local is not None:
            h = h + local_term(self.g.local, self.W_local, near, x)
        return self.g.head(self.g.blocks(h))

    @torch.no_grad()
    def sample(
        self,
        obj: Context,
        n: int,
        generator: torch.Generator | None = None,
        noise_scale: float = 1.0,
        on_step: Callable[[int, float], None] | None = None,
        guide: Callable[[int, torch.Tensor], torch.Tensor | None] | None = None,
        steps: int | None = None,
    ) -> torch.Tensor:
        """n grasp states of ONE object (obj: `GraspGenerator.encode` of its cloud), as
        `GraspGenerator.sample(obj, zeros(n), generator, noise_scale, steps)` draws them;
        `on_step(t, seconds)` after each reverse step t (the per-phase profile of `make
        bench-infer`); t counts the reverse steps, S - 1 down to 0.

        `guide(t, x0)`, given each grasp's predicted end state x0 (n, D) at step t, returns a
        (n,) bool mask of the grasps to keep, or None to keep all; the others are replaced by
        copies of kept ones drawn at random (`resample`) before the step, whose fresh noise
        then parts the copies. Without a guide the draws are exactly those of
        `GraspGenerator.sample`."""
        g = self.g
        if not 0.0 <= noise_scale <= 1.0:
            raise ValueError(f"noise_scale must be in [0, 1], got {noise_scale}")
        x = torch.randn(
            (n, g.cfg.state_dim), generator=generator, device=obj.emb.device, dtype=obj.emb.dtype
        )
        ob = self.object_bias(obj.emb)  # (1, h)
        sched = g.schedules(steps)
        for t in reversed(range(sched[0].num_steps)):
            t0 = time.perf_counter()
            e = self.eps(x, ob + self.step_bias[int(sched[0].timesteps[t])], obj.near)
            if guide is not None:
                x, e = resample(x, e, guide(t, predict_x0(sched, x, e, t)), generator)
            x = torch.cat(
                [
                    sched[0].step(e[:, :3], t, x[:, :3], generator, noise_scale),
                    sched[1].step(e[:, 3:], t, x[:, 3:], generator, noise_scale),
                ],
                1,
            )
            if on_step is not None:
                on_step(t, time.perf_counter() - t0)
        return x


def predict_x0(
    sched: tuple[NoiseSchedule, NoiseSchedule], x: torch.Tensor, e: torch.Tensor, t: int
) -> torch.Tensor:
    """(n, D) the end states the noise prediction e implies from x at reverse step t of the
    (translation, rotation) schedules `sched` (clipped as the reverse step clips them)."""
    tt = torch.full((len(x),), t, dtype=torch.long, device=x.device)
    return torch.cat(
        [sched[0].predict_x0(x[:, :3], e[:, :3], tt), sched[1].predict_x0(x[:, 3:], e[:, 3:], tt)],
        1,
    )


def resample(
    x: torch.Tensor, e: torch.Tensor, keep: torch.Tensor | None, generator: torch.Generator | None
) -> tuple[torch.Tensor, torch.Tensor]:
    """x and e with each row not in `keep` replaced by a kept row drawn uniformly at random
    (a particle filter's resampling with weights 1 for kept, 0 for dropped grasps). Unchanged
    when keep is None, keeps all, or keeps none (nothing to copy from)."""
    if keep is None or bool(keep.all()) or not bool(keep.any()):
        return x, e
    kept = torch.nonzero(keep).flatten()
    drop = torch.nonzero(~keep).flatten()
    pick = kept[torch.randint(len(kept), (len(drop),), generator=generator, device=x.device)]
    x, e = x.clone(), e.clone()
    x[drop], e[drop] = x[pick], e[pick]
    return x, e


class Scorer(nn.Module):
    """`GraspDiscriminator.logits` of ONE cloud's grasps, the object part of its fusion once."""

    def __init__(self, d: GraspDiscriminator):
        super().__init__()
        self.d, self.b = d, d.fuse.bias.detach()
        self.W_obj, w_grasp, *w_local = fusion_thirds(d.fuse, d.cfg.hidden)
        self.W_local = w_local[0] if w_local else None  # the local geometry's part, if any
        with torch.no_grad():
            self.grasp = MergedGraspEmbedding(d.grasp_mlp, w_grasp)

    @torch.no_grad()
    def logits(self, ctx: Context, x: torch.Tensor) -> torch.Tensor:
        """(G,) logits of grasps x (G, 6) on the one cloud of ctx (`GraspDiscriminator.context`)."""
        d = self.d
        h = self.grasp(x) + F.linear(d.obj_proj(ctx.emb), self.W_obj, self.b)  # (1, h) broadcast
        if self.W_local is not None:
            h = h + local_term(d.local, self.W_local, ctx.near, x)
        return d.head(d.blocks(h))[:, 0]
