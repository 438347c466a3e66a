"""The grasp discriminator (docs/design.md §13): object embedding + MLP grasp embedding -> one logit.

Following the paper, the object encoder is the trained generator's, frozen and reused (the
official code trains a second encoder instead; not offered here). Because a grasp is
6 numbers (not a gripper point cloud), scoring G grasps costs one encoder pass plus an MLP over
G rows: memory grows with G only.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import nn

from opengraspgen.model.encoders import EncoderConfig, build_encoder
from opengraspgen.model.generator import GraspEmbedding, ResBlock, mlp_head


@dataclass(frozen=True)
class DiscriminatorConfig:
    encoder: EncoderConfig  # the generator's encoder (frozen)
    hidden: int  # width of the grasp embedding and of the head's input halves
    fourier_bands: int  # Fourier features of the grasp state (see generator.GraspEmbedding)
    n_res_blocks: int  # residual blocks after fusing object and grasp embeddings


class GraspDiscriminator(nn.Module):
    def __init__(self, cfg: DiscriminatorConfig, encoder: nn.Module | None = None):
        super().__init__()
        self.cfg = cfg
        h = cfg.hidden
        self.encoder = encoder if encoder is not None else build_encoder(cfg.encoder)
        self.encoder.requires_grad_(False)
        self.obj_proj = nn.Linear(self.encoder.out_dim, h)
        self.grasp_mlp = GraspEmbedding(cfg.fourier_bands, h)
        self.fuse = nn.Linear(2 * h, h)
        self.blocks = nn.Sequential(*[ResBlock(h) for _ in range(cfg.n_res_blocks)])
        self.head = mlp_head(h, 1)

    def embed(self, points: torch.Tensor) -> torch.Tensor:
        """(B, N, 3) clouds (centred, times kappa) -> (B, D) encoder embeddings."""
        with torch.no_grad():
            return self.encoder(points)

    def logits(self, emb: torch.Tensor, index: torch.Tensor, x: torch.Tensor) -> torch.Tensor:
        """(G,) logits of grasps x (G, 6) on objects emb[index] (emb from `embed`)."""
        f = torch.cat([self.obj_proj(emb)[index], self.grasp_mlp(x)], 1)
        return self.head(self.blocks(self.fuse(f)))[:, 0]

    def forward(self, emb: torch.Tensor, index: torch.Tensor, x: torch.Tensor) -> torch.Tensor:
        """= logits (so DistributedDataParallel can wrap the model)."""
        return self.logits(emb, index, x)

    @torch.no_grad()
    def score(self, points: torch.Tensor, x: torch.Tensor) -> torch.Tensor:
        """Success probabilities (G,) of grasps x (G, 6) on ONE cloud points (1, N, 3)."""
        emb = self.embed(points)
        return torch.sigmoid(
            self.logits(emb, torch.zeros(x.shape[0], dtype=torch.long, device=x.device), x)
        )
