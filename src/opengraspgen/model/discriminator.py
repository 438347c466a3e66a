"""The grasp discriminator (docs/design.md §13): object embedding + MLP grasp embedding [+ the
local geometry around the grasp] -> one logit.

Following the paper, the object encoder is the trained generator's, frozen and reused (the
official code trains a second encoder instead; not offered here). Because a grasp is
6 numbers (not a gripper point cloud), scoring G grasps costs one encoder pass plus an MLP over
G rows: memory grows with G only.

With a `local` config (`model.local_geometry`) each grasp also reads the cloud points nearest its
TCP in its own frame: the input is then the embedding and the thinned cloud (`context`). Without
one (checkpoints written before it) the model is the embedding-only one.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import torch
from torch import nn

from opengraspgen.model.checkpoint import CheckpointInfo, load_network
from opengraspgen.model.encoders import EncoderConfig, build_encoder
from opengraspgen.model.generator import GraspEmbedding, ResBlock, mlp_head
from opengraspgen.model.local_geometry import Context, LocalGeometry, LocalGeometryConfig, context


@dataclass(frozen=True)
class DiscriminatorConfig:
    encoder: EncoderConfig  # the generator's encoder (frozen)
    hidden: int  # width of the grasp embedding and of the head's input parts
    fourier_bands: int  # Fourier features of the grasp state (see generator.GraspEmbedding)
    n_res_blocks: int  # residual blocks after fusing object and grasp embeddings
    local: LocalGeometryConfig | None = None  # the grasp's local geometry; None: not read


class GraspDiscriminator(nn.Module):
    def __init__(self, cfg: DiscriminatorConfig, encoder: nn.Module | None = None):
        super().__init__()
        self.cfg = cfg
        h = cfg.hidden
        self.encoder = encoder if encoder is not None else build_encoder(cfg.encoder)
        self.encoder.requires_grad_(False)
        self.obj_proj = nn.Linear(self.encoder.out_dim, h)
        self.grasp_mlp = GraspEmbedding(cfg.fourier_bands, h)
        self.local = None if cfg.local is None else LocalGeometry(cfg.local, h)
        self.fuse = nn.Linear((2 if self.local is None else 3) * h, h)
        self.blocks = nn.Sequential(*[ResBlock(h) for _ in range(cfg.n_res_blocks)])
        self.head = mlp_head(h, 1)

    def embed(self, points: torch.Tensor) -> torch.Tensor:
        """(B, N, 3) clouds (centred, times kappa) -> (B, D) encoder embeddings."""
        with torch.no_grad():
            return self.encoder(points)

    def context(self, points: torch.Tensor, emb: torch.Tensor | None = None) -> Context:
        """(B, N, 3) clouds -> their Context (emb: their embeddings when already computed)."""
        return context(self.embed(points) if emb is None else emb, points, self.local)

    def logits(self, ctx: Context, index: torch.Tensor, x: torch.Tensor) -> torch.Tensor:
        """(G,) logits of grasps x (G, 6) on clouds ctx[index] (ctx from `context`)."""
        parts = [self.obj_proj(ctx.emb)[index], self.grasp_mlp(x)]
        if self.local is not None:
            parts.append(self.local(ctx.near[index], x))
        return self.head(self.blocks(self.fuse(torch.cat(parts, 1))))[:, 0]

    def forward(self, ctx: Context, index: torch.Tensor, x: torch.Tensor) -> torch.Tensor:
        """= logits (so DistributedDataParallel can wrap the model)."""
        return self.logits(ctx, index, x)

    @torch.no_grad()
    def score(self, cloud: torch.Tensor | Context, x: torch.Tensor) -> torch.Tensor:
        """Success probabilities (G,) of grasps x (G, 6) on ONE cloud: its points (1, N, 3), or
        its `context` when several sets of grasps are scored on it (encoded once)."""
        ctx = cloud if isinstance(cloud, Context) else self.context(cloud)
        zeros = torch.zeros(x.shape[0], dtype=torch.long, device=x.device)
        return torch.sigmoid(self.logits(ctx, zeros, x))


def load_discriminator(
    folder: str | Path, device: str | torch.device = "cpu"
) -> tuple[GraspDiscriminator, CheckpointInfo]:
    """A discriminator checkpoint (model.checkpoint's format). It lives here, not in checkpoint.py,
    so that the generator's code (which imports checkpoint.py) does not include this file: an
    edit here reruns the discriminators, not the generator."""
    return load_network(folder, "discriminator", DiscriminatorConfig, GraspDiscriminator, device)
