"""The grasp generator: a DDPM over grasp states x = [kappa t, r] conditioned on an object point
cloud (docs/design.md §12); r is the rotation as omega / pi or in the continuous 6-D form
(`GeneratorConfig.rotation`, model/state.py).

Network (the official layout, narrower by default for CPU): the object encoder pools the cloud to
one embedding per object, computed once and shared by all that object's grasps; a sinusoidal
timestep embedding and an MLP grasp embedding; concatenation -> residual MLP blocks -> a head
predicting the noise epsilon (hidden -> hidden/2 -> hidden/4 -> state size: 6 or 9).

With a `local` config (`train_generator.local_geometry`) each grasp also reads, at every
denoising step, the cloud points nearest its current TCP in its current frame
(`model.local_geometry`, as the discriminator does): the condition is then the embedding and
the thinned cloud (`encode`). Without one (checkpoints written before it) the network is the
embedding-only one.

Translation and rotation have separate noise schedules (`NoiseSchedule`) that share the timestep
index. The reverse loop is explicit in `sample`; `denoising_score` is a cheap likelihood proxy (the
negative denoising error averaged over timesteps, i.e. a Monte-Carlo ELBO up to constants) used as
the "generator's own score" when no discriminator ranks the grasps.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch
from torch import nn

from opengraspgen.model.encoders import EncoderConfig, build_encoder
from opengraspgen.model.local_geometry import Context, LocalGeometry, LocalGeometryConfig, context
from opengraspgen.model.schedule import NoiseSchedule, ScheduleConfig
from opengraspgen.model.state import Rotation, state_dim


@dataclass(frozen=True)
class GeneratorConfig:
    """Everything that builds the network (stored in the checkpoint's config JSON)."""

    encoder: EncoderConfig
    hidden: int  # width of the fused features and residual blocks (official: 1536)
    n_res_blocks: int  # residual MLP blocks after the fusion (official: 3)
    time_embed_dim: int  # sinusoidal timestep embedding size
    fourier_bands: int  # grasp state -> [x, sin(2^k pi x), cos(2^k pi x)], k < bands, before its MLP (0 = raw x)
    translation_schedule: ScheduleConfig
    rotation_schedule: ScheduleConfig
    rotation: Rotation = "axis_angle"  # the state's rotation part: omega / pi, or "6d" (no cut)
    local: LocalGeometryConfig | None = None  # the grasp's local geometry; None: not read

    @property
    def state_dim(self) -> int:
        return state_dim(self.rotation)

    def validate(self) -> None:
        if self.hidden < 8 or self.hidden % 4:
            raise ValueError(f"hidden must be a multiple of 4 and >= 8, got {self.hidden}")
        if self.translation_schedule.num_steps != self.rotation_schedule.num_steps:
            raise ValueError("translation and rotation schedules need the same num_steps")


def timestep_embedding(t: torch.Tensor, dim: int) -> torch.Tensor:
    """Sinusoidal embedding of integer timesteps (G,) -> (G, dim) (Transformer/DDPM style)."""
    half = dim // 2
    freqs = torch.exp(
        -math.log(10000.0) * torch.arange(half, device=t.device, dtype=torch.float32) / half
    )
    a = t.float()[:, None] * freqs[None]
    emb = torch.cat([torch.sin(a), torch.cos(a)], 1)
    return nn.functional.pad(emb, (0, dim - 2 * half))


class GraspEmbedding(nn.Module):
    """MLP embedding of grasp states (G, D), on Fourier features of the state.

    A plain MLP on 6 raw numbers is slow to resolve centimetre differences (spectral bias: a
    discriminator separating grasps 2 cm apart sat at chance for ~1800 steps); sin/cos features at
    frequencies 2^k pi (k < bands) make such fine structure easy to fit (Tancik et al. 2020)."""

    def __init__(self, bands: int, width: int, dim: int = 6):
        super().__init__()
        self.register_buffer(
            "freqs", (2.0 ** torch.arange(bands, dtype=torch.float32)) * math.pi, persistent=False
        )
        self.mlp = nn.Sequential(
            nn.Linear(dim * (1 + 2 * bands), width), nn.SiLU(), nn.Linear(width, width)
        )

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        a = (x[:, :, None] * self.freqs).flatten(1)
        return self.mlp(torch.cat([x, torch.sin(a), torch.cos(a)], 1))


class ResBlock(nn.Module):
    def __init__(self, width: int):
        super().__init__()
        self.net = nn.Sequential(
            nn.LayerNorm(width), nn.Linear(width, width), nn.SiLU(), nn.Linear(width, width)
        )

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return x + self.net(x)


def mlp_head(width: int, out: int) -> nn.Sequential:
    """width -> width/2 -> width/4 -> out (official 1536 -> 768 -> 384 -> 6)."""
    return nn.Sequential(
        nn.LayerNorm(width),
        nn.Linear(width, width // 2),
        nn.SiLU(),
        nn.Linear(width // 2, width // 4),
        nn.SiLU(),
        nn.Linear(width // 4, out),
    )


class GraspGenerator(nn.Module):
    def __init__(self, cfg: GeneratorConfig):
        super().__init__()
        cfg.validate()
        self.cfg = cfg
        h = cfg.hidden
        self.encoder = build_encoder(cfg.encoder)
        self.obj_proj = nn.Linear(self.encoder.out_dim, h)
        self.time_mlp = nn.Sequential(nn.Linear(cfg.time_embed_dim, h), nn.SiLU(), nn.Linear(h, h))
        self.grasp_mlp = GraspEmbedding(cfg.fourier_bands, h, cfg.state_dim)
        self.local = None if cfg.local is None else LocalGeometry(cfg.local, h, cfg.rotation)
        self.fuse = nn.Linear((3 if self.local is None else 4) * h, h)
        self.blocks = nn.Sequential(*[ResBlock(h) for _ in range(cfg.n_res_blocks)])
        self.head = mlp_head(h, cfg.state_dim)
        self.sched_t = NoiseSchedule(cfg.translation_schedule)
        self.sched_r = NoiseSchedule(cfg.rotation_schedule)

    @property
    def num_steps(self) -> int:
        return self.sched_t.num_steps

    def encode(self, points: torch.Tensor, emb: torch.Tensor | None = None) -> Context:
        """(B, N, 3) clouds (centred, times kappa) -> what the grasps are conditioned on: the
        (B, hidden) object features and, with local geometry, the thinned clouds. `emb`: the
        clouds' encoder outputs when already computed."""
        emb = self.encoder(points) if emb is None else emb
        return context(self.obj_proj(emb), points, self.local)

    def eps(
        self, obj: Context, index: torch.Tensor, x_t: torch.Tensor, t: torch.Tensor
    ) -> torch.Tensor:
        """Predicted noise (G, D) for grasps x_t (G, D) of objects obj[index] (`encode`) at
        timesteps t (G,)."""
        parts = [
            obj.emb[index],
            self.time_mlp(timestep_embedding(t, self.cfg.time_embed_dim)),
            self.grasp_mlp(x_t),
        ]
        if self.local is not None:
            parts.append(self.local(obj.near[index], x_t))
        return self.head(self.blocks(self.fuse(torch.cat(parts, 1))))

    def noised(self, x0: torch.Tensor, noise: torch.Tensor, t: torch.Tensor) -> torch.Tensor:
        return torch.cat(
            [
                self.sched_t.add_noise(x0[:, :3], noise[:, :3], t),
                self.sched_r.add_noise(x0[:, 3:], noise[:, 3:], t),
            ],
            1,
        )

    def loss(
        self,
        points: torch.Tensor,
        index: torch.Tensor,
        x0: torch.Tensor,
        t: torch.Tensor,
        noise: torch.Tensor,
    ) -> torch.Tensor:
        """Training loss: per-grasp L2 norm of the epsilon error, translation + rotation, averaged.

        points (B, N, 3); index (G,) object of each grasp; x0 (G, D) clean states; t (G,) timesteps;
        noise (G, D). The caller draws t and noise, so a batch split across DDP ranks sees exactly
        the draws a single process would."""
        obj = self.encode(points)
        err = self.eps(obj, index, self.noised(x0, noise, t), t) - noise
        return (err[:, :3].norm(dim=1) + err[:, 3:].norm(dim=1)).mean()

    def forward(self, points, index, x0, t, noise) -> torch.Tensor:
        """The training loss (so DistributedDataParallel can wrap the model)."""
        return self.loss(points, index, x0, t, noise)

    @torch.no_grad()
    def sample(
        self,
        obj: Context,
        index: torch.Tensor,
        generator: torch.Generator | None = None,
        noise_scale: float = 1.0,
        steps: int | None = None,
    ) -> torch.Tensor:
        """The reverse loop: x_T ~ N(0, I) -> x_0 in T steps, for grasps of objects obj[index];
        each step's fresh noise is scaled by `noise_scale` (1 = the DDPM sampler it was trained
        for, 0 = the posterior means; `NoiseSchedule.step`). `steps` < T visits T's timesteps
        evenly spaced (`NoiseSchedule.respaced`); None: all T."""
        if not 0.0 <= noise_scale <= 1.0:
            raise ValueError(f"noise_scale must be in [0, 1], got {noise_scale}")
        sched_t, sched_r = self.schedules(steps)
        x = torch.randn(
            (index.shape[0], self.cfg.state_dim),
            generator=generator,
            device=obj.emb.device,
            dtype=obj.emb.dtype,
        )
        for i in reversed(range(sched_t.num_steps)):
            tt = torch.full(
                (x.shape[0],), int(sched_t.timesteps[i]), dtype=torch.long, device=x.device
            )
            e = self.eps(obj, index, x, tt)
            x = torch.cat(
                [
                    sched_t.step(e[:, :3], i, x[:, :3], generator, noise_scale),
                    sched_r.step(e[:, 3:], i, x[:, 3:], generator, noise_scale),
                ],
                1,
            )
        return x

    def reverse_steps(self, at_most: int) -> int | None:
        """`steps` for a reverse loop of at most `at_most` steps (0: all T; the params'
        `sample_steps`): None where that is all T, so a checkpoint trained at fewer timesteps
        is sampled at all of them."""
        return None if at_most <= 0 or at_most >= self.num_steps else at_most

    def schedules(self, steps: int | None = None) -> tuple[NoiseSchedule, NoiseSchedule]:
        """The translation and rotation schedules of a reverse loop of `steps` (None: all T)."""
        if steps is None:
            return self.sched_t, self.sched_r
        return self.sched_t.respaced(steps), self.sched_r.respaced(steps)

    @torch.no_grad()
    def denoising_score(
        self,
        obj: Context,
        index: torch.Tensor,
        x0: torch.Tensor,
        draws: int = 2,
        generator: torch.Generator | None = None,
        steps: int | None = None,
    ) -> torch.Tensor:
        """(G,) negative mean squared denoising error over the timesteps and `draws` noise draws:
        higher = more likely under the model (a Monte-Carlo ELBO proxy, uniform timestep weights).
        The timesteps are all T, or the `steps` evenly spaced ones a respaced sampler visits."""
        timesteps = self.schedules(steps)[0].timesteps.tolist()
        total = torch.zeros(x0.shape[0], device=x0.device)
        for t in timesteps:
            tt = torch.full((x0.shape[0],), t, dtype=torch.long, device=x0.device)
            for _ in range(draws):
                noise = torch.randn(x0.shape, generator=generator, device=x0.device, dtype=x0.dtype)
                total += (
                    (self.eps(obj, index, self.noised(x0, noise, tt), tt) - noise).pow(2).sum(1)
                )
        return -total / (len(timesteps) * draws)
