"""DDPM noise schedules for the grasp generator (docs/design.md §12), as small serialisable objects.

A schedule owns the betas of a T-step forward process and the three operations the training and
sampling loops need: `add_noise` (forward process q(x_t | x_0)), `predict_x0` (from an
epsilon prediction, clipped to [-1, 1]) and `step` (one reverse step x_t -> x_{t-1}, posterior
mean + variance). The reverse loop itself stays in the caller.

Kinds:
- "cosine" (default; Nichol & Dhariwal 2021): alpha_bar follows cos^2, so the last step is (almost)
  pure noise even with T = 10, which is what sampling from N(0, I) assumes.
- "scaled_linear": the official GraspGen translation schedule, betas linear in sqrt from
  beta_start to beta_end. With 1e-4 -> 0.02 and T = 10 its final alpha_bar is ~0.93: the forward
  process never reaches noise although sampling starts from N(0, I). Kept for comparison.
- "linear": betas linear from beta_start to beta_end.
- "log_snr_linear": log(alpha_bar / (1 - alpha_bar)) falls linearly from logsnr_max at t = 0 to
  logsnr_min at t = T - 1 (alpha_bar = sigmoid(logSNR)). With T = 10 this is the only kind that
  both starts near x0 (logSNR 9: noise std 0.011, ~3 mm at kappa 4) and ends at noise (-9:
  alpha_bar 1e-4). Cosine's first step already has noise std 0.17 (4 cm at kappa 4): its last
  reverse step returns the posterior mean at that blur, which averages nearby grasp modes.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Literal

import torch

Kind = Literal["cosine", "linear", "scaled_linear", "log_snr_linear"]


@dataclass(frozen=True)
class ScheduleConfig:
    kind: Kind
    num_steps: int  # T: diffusion steps at train and sample time (GraspGen: 10)
    beta_start: float | None = None  # linear kinds only (needed there)
    beta_end: float | None = None  # linear kinds only (needed there)
    cosine_s: float | None = (
        None  # cosine kind only (needed there): small offset keeping beta_0 away from 0 (0.008)
    )
    max_beta: float = 0.999  # cap on any beta (cosine's last beta would otherwise be 1)
    logsnr_max: float = 9.0  # log_snr_linear only: log SNR at t = 0
    logsnr_min: float = -9.0  # log_snr_linear only: log SNR at t = T - 1

    def validate(self) -> None:
        if self.num_steps < 1:
            raise ValueError(f"num_steps must be >= 1, got {self.num_steps}")
        if not 0 < self.max_beta <= 1:
            raise ValueError(f"max_beta must be in (0, 1], got {self.max_beta}")
        if self.kind == "log_snr_linear" and not self.logsnr_min < self.logsnr_max:
            raise ValueError(
                f"need logsnr_min < logsnr_max, got {self.logsnr_min}, {self.logsnr_max}"
            )
        if self.kind in ("linear", "scaled_linear") and (
            self.beta_start is None or self.beta_end is None
        ):
            raise ValueError(f"kind {self.kind!r} needs beta_start and beta_end")
        if self.kind == "cosine" and self.cosine_s is None:
            raise ValueError("kind 'cosine' needs cosine_s")
        if self.kind in ("linear", "scaled_linear") and not 0 < self.beta_start < self.beta_end < 1:
            raise ValueError(
                f"need 0 < beta_start < beta_end < 1, got {self.beta_start}, {self.beta_end}"
            )


def _betas(c: ScheduleConfig) -> torch.Tensor:
    T = c.num_steps
    if c.kind == "linear":
        b = torch.linspace(c.beta_start, c.beta_end, T, dtype=torch.float64)
    elif c.kind == "log_snr_linear":
        frac = torch.arange(T, dtype=torch.float64) / max(1, T - 1)
        ab = torch.sigmoid(c.logsnr_max + (c.logsnr_min - c.logsnr_max) * frac)
        b = 1 - ab / torch.cat([torch.ones(1, dtype=torch.float64), ab[:-1]])
    elif c.kind == "scaled_linear":
        b = (
            torch.linspace(math.sqrt(c.beta_start), math.sqrt(c.beta_end), T, dtype=torch.float64)
            ** 2
        )
    else:
        f = lambda t: math.cos((t / T + c.cosine_s) / (1 + c.cosine_s) * math.pi / 2) ** 2
        b = torch.tensor([1 - f(i + 1) / f(i) for i in range(T)], dtype=torch.float64)
    return b.clamp(max=c.max_beta)


class NoiseSchedule:
    """Precomputed schedule tensors (float64 for the constants, cast to the data's dtype).

    Every tensor is indexed by the reverse loop's step i; `timesteps[i]` is the timestep the
    network was trained at for that step (i itself, unless `respaced`)."""

    def __init__(self, config: ScheduleConfig):
        config.validate()
        self.config = config
        self._set(_betas(config), torch.arange(config.num_steps))

    def respaced(self, steps: int) -> NoiseSchedule:
        """The same forward process visited at `steps` of its T timesteps, evenly spaced from the
        first to the last (Nichol & Dhariwal 2021, "improved DDPM", §4): a network trained at T
        timesteps sampled in fewer reverse steps. Its betas are those of the coarser chain,
        1 - abar[t_i] / abar[t_(i-1)]."""
        T = self.num_steps
        if not 1 <= steps <= T:
            raise ValueError(f"steps must be in [1, {T}] (the trained timesteps), got {steps}")
        if steps == T:
            return self
        ts = torch.linspace(0, T - 1, steps, dtype=torch.float64).round().long()
        ab = self.alphas_cumprod[ts]
        out = object.__new__(NoiseSchedule)
        out.config = self.config
        out._set(1 - ab / torch.cat([torch.ones(1, dtype=torch.float64), ab[:-1]]), ts)
        return out

    def _set(self, betas: torch.Tensor, timesteps: torch.Tensor) -> None:
        self.timesteps = timesteps  # (S,) long: the network's timestep of each step
        self.betas = betas  # (S,)
        self.alphas = 1.0 - self.betas
        self.alphas_cumprod = torch.cumprod(self.alphas, 0)  # alpha_bar_t, t = 0..T-1
        prev = torch.cat([torch.ones(1, dtype=torch.float64), self.alphas_cumprod[:-1]])
        self.alphas_cumprod_prev = prev
        # variance of q(x_{t-1} | x_t, x_0): beta_t (1 - abar_{t-1}) / (1 - abar_t)
        self.posterior_variance = self.betas * (1 - prev) / (1 - self.alphas_cumprod)

    @property
    def num_steps(self) -> int:
        """Reverse steps (T, or fewer when `respaced`)."""
        return len(self.betas)

    def to_dict(self) -> dict:
        return asdict(self.config)

    @classmethod
    def from_dict(cls, d: dict) -> NoiseSchedule:
        return cls(ScheduleConfig(**d))

    def _at(self, v: torch.Tensor, t: torch.Tensor, like: torch.Tensor) -> torch.Tensor:
        """v[t] shaped to broadcast over `like` (t: (B,) long, like: (B, ...))."""
        out = v.to(like.device)[t].to(like.dtype)
        return out.reshape(-1, *([1] * (like.dim() - 1)))

    def add_noise(self, x0: torch.Tensor, noise: torch.Tensor, t: torch.Tensor) -> torch.Tensor:
        """x_t = sqrt(abar_t) x0 + sqrt(1 - abar_t) eps.   x0, noise: (B, D); t: (B,)"""
        ab = self._at(self.alphas_cumprod, t, x0)
        return ab.sqrt() * x0 + (1 - ab).sqrt() * noise

    def predict_x0(
        self, x_t: torch.Tensor, eps: torch.Tensor, t: torch.Tensor, clip: bool = True
    ) -> torch.Tensor:
        ab = self._at(self.alphas_cumprod, t, x_t)
        x0 = (x_t - (1 - ab).sqrt() * eps) / ab.sqrt()
        return x0.clamp(-1.0, 1.0) if clip else x0

    def step(
        self,
        eps: torch.Tensor,
        t: int,
        x_t: torch.Tensor,
        generator: torch.Generator | None = None,
        noise_scale: float = 1.0,
    ) -> torch.Tensor:
        """One reverse step x_t -> x_{t-1} from an epsilon prediction, with x0 clipped to [-1, 1].
        The fresh noise is the posterior's standard deviation times `noise_scale` (1 = DDPM;
        < 1 samples "colder", nearer the learnt modes: docs/learning.md, Lever 7)."""
        tt = torch.full((x_t.shape[0],), t, dtype=torch.long, device=x_t.device)
        x0 = self.predict_x0(x_t, eps, tt)
        ab, ab_prev = (
            self._at(self.alphas_cumprod, tt, x_t),
            self._at(self.alphas_cumprod_prev, tt, x_t),
        )
        beta, alpha = self._at(self.betas, tt, x_t), self._at(self.alphas, tt, x_t)
        # posterior mean of q(x_{t-1} | x_t, x0)
        mean = (ab_prev.sqrt() * beta / (1 - ab)) * x0 + (
            alpha.sqrt() * (1 - ab_prev) / (1 - ab)
        ) * x_t
        if t == 0:
            return mean
        var = self._at(self.posterior_variance, tt, x_t)
        z = torch.randn(x_t.shape, generator=generator, dtype=x_t.dtype, device=x_t.device)
        return mean + noise_scale * var.sqrt() * z
