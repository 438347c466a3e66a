"""What a grasp's fingers would touch: the cloud points nearest its TCP, in the grasp's own frame,
as one feature vector (docs/design.md §13, "Local geometry"); read by the discriminator and, as
an option, by the generator at each reverse step (§12).

The object encoder gives one embedding per cloud; a discriminator that sees only that embedding
and the grasp's 6 numbers has to work out from them which surface lies between the fingers, and
on the 22 test objects it ranked the filtered grasps at 0.63-0.67 where the oracle ranking
reaches 0.92. This module hands it the surface directly, as GPD (ten Pas et al. 2017) and
Contact-GraspNet do with the points in the gripper's closing region:

1. the cloud, thinned to `cloud_points` points (every n-th: training and inference clouds are
   resampled in random order, so this is a random subset);
2. each point moved into the grasp's frame, q = R^T (p - t), relative to the TCP `tcp`, divided
   by `scale` (so the gripper's opening is about one unit whatever kappa is);
3. the `points` nearest the TCP, each through a shared MLP (`widths`), max-pooled over the
   points (PointNet), then a LayerNorm and a Linear to the discriminator's width.

The feature is a function of the grasp-frame coordinates only: moving the cloud and the grasp
together by any rigid motion leaves it unchanged, and it is differentiable in the grasp (the
choice of neighbours is not). Lengths are metres in the config; the module works in the
networks' kappa-scaled units.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch
from torch import nn

from opengraspgen.model.state import Rotation


@dataclass(frozen=True)
class LocalGeometryParams:
    """`local_geometry:` of `train_discriminator` or `train_generator`: the points around each
    grasp's TCP the network reads."""

    points: int  # nearest cloud points to the TCP; 0 = no local feature (embedding only)
    cloud_points: int  # the cloud is thinned to this many points before the search
    scale: float  # m, grasp-frame coordinates are divided by this (about the half opening)
    widths: tuple[int, ...]  # the per-point MLP's widths (PointNet), the last pooled

    def config(self, tcp: tuple[float, float, float], kappa: float) -> LocalGeometryConfig | None:
        """The model's config, centred on `tcp` (the gripper's grasp centre, base frame, m);
        None when off."""
        if self.points == 0:
            return None
        tcp = tuple(float(v) for v in tcp)
        return LocalGeometryConfig(
            self.points, self.cloud_points, self.scale, self.widths, tcp, kappa
        )


@dataclass(frozen=True)
class LocalGeometryConfig:
    points: int  # nearest cloud points to the TCP the feature reads
    cloud_points: int  # the cloud is thinned to this many points before the neighbour search
    scale: float  # m: grasp-frame coordinates are divided by this (about the half opening)
    widths: tuple[int, ...]  # the per-point MLP's widths; the last is the pooled feature's size
    tcp: tuple[float, float, float]  # m, gripper base frame: the centre of the neighbourhood
    kappa: float  # the networks' translation scale (the generator's): lengths above x kappa

    def validate(self) -> None:
        if self.points < 1 or self.cloud_points < 1:
            raise ValueError(
                f"local geometry: points and cloud_points must be >= 1, got {self.points}, "
                f"{self.cloud_points}"
            )
        if not (self.scale > 0 and self.kappa > 0):
            raise ValueError(
                f"local geometry: scale and kappa must be > 0, got {self.scale}, {self.kappa}"
            )
        if len(self.widths) == 0 or any(w < 1 for w in self.widths):
            raise ValueError(
                f"local geometry: widths must be non-empty and >= 1, got {self.widths}"
            )


def rotation_from_state(r: torch.Tensor) -> torch.Tensor:
    """(G, 3) axis-angle states omega / pi (model.state) -> (G, 3, 3) rotations (Rodrigues),
    differentiable; the direction of a zero rotation is taken as any axis (its term vanishes)."""
    omega = r * math.pi
    theta = omega.norm(dim=1, keepdim=True)
    k = omega / theta.clamp_min(1e-12)
    zero = torch.zeros_like(k[:, 0])
    K = torch.stack(
        [zero, -k[:, 2], k[:, 1], k[:, 2], zero, -k[:, 0], -k[:, 1], k[:, 0], zero], 1
    ).view(-1, 3, 3)
    s, c = torch.sin(theta)[:, :, None], torch.cos(theta)[:, :, None]
    eye = torch.eye(3, dtype=r.dtype, device=r.device)
    return eye + s * K + (1.0 - c) * (K @ K)


def rotation_from_6d(r: torch.Tensor) -> torch.Tensor:
    """(G, 6) 6-D states [closing axis, approach axis] (any scale) -> (G, 3, 3) rotations, by
    Gram-Schmidt from the approach axis as `model.state.six_d_to_rotation` (differentiable)."""
    z = nn.functional.normalize(r[:, 3:], dim=1, eps=1e-12)
    x = r[:, :3] - (r[:, :3] * z).sum(1, keepdim=True) * z
    x = nn.functional.normalize(x, dim=1, eps=1e-12)
    return torch.stack([x, torch.cross(z, x, dim=1), z], 2)


ROTATIONS = {"axis_angle": rotation_from_state, "6d": rotation_from_6d}


def thin(points: torch.Tensor, n: int) -> torch.Tensor:
    """(B, N, 3) -> (B, <= n, 3): every ceil(N / n)-th point."""
    return points[:, :: max(1, math.ceil(points.shape[1] / n))]


@dataclass
class Context:
    """What a network reads of B clouds: their embeddings (B, D) and, with local geometry, the
    thinned clouds (B, M, 3) (else None). Built by `context` (`GraspGenerator.encode`,
    `GraspDiscriminator.context`)."""

    emb: torch.Tensor
    near: torch.Tensor | None

    def __getitem__(self, i) -> Context:
        return Context(self.emb[i], None if self.near is None else self.near[i])


def context(emb: torch.Tensor, points: torch.Tensor, local: LocalGeometry | None) -> Context:
    """The Context of clouds `points` (B, N, 3) with embeddings `emb`: the clouds thinned to the
    local block's `cloud_points` when the network has one (`local`), else none."""
    return Context(emb, None if local is None else thin(points, local.cfg.cloud_points))


class LocalGeometry(nn.Module):
    """(thinned clouds (G, M, 3), grasp states (G, 3 + rotation)) -> (G, out) features;
    kappa-scaled units. `rotation` is the states' rotation form (model.state)."""

    def __init__(self, cfg: LocalGeometryConfig, out: int, rotation: Rotation = "axis_angle"):
        super().__init__()
        cfg.validate()
        self.cfg = cfg
        self.rotation = ROTATIONS[rotation]
        self.k = cfg.points
        self.inv_scale = 1.0 / (cfg.scale * cfg.kappa)
        self.register_buffer(
            "tcp", torch.tensor(cfg.tcp, dtype=torch.float32) * cfg.kappa, persistent=False
        )
        layers, width = [], 3
        for i, w in enumerate(cfg.widths):
            layers.append(nn.Linear(width, w))
            if i < len(cfg.widths) - 1:
                layers.append(nn.ReLU())
            width = w
        self.mlp = nn.Sequential(*layers)
        self.out = nn.Sequential(nn.LayerNorm(width), nn.Linear(width, out))

    def neighbours(self, cloud: torch.Tensor, x: torch.Tensor) -> torch.Tensor:
        """(G, k, 3) the k points of each grasp's cloud nearest its TCP, in its frame, scaled."""
        R = self.rotation(x[:, 3:])
        q = torch.bmm(cloud - x[:, None, :3], R) - self.tcp  # rows (p - t) R = (R^T (p - t))^T
        k = min(self.k, q.shape[1])
        idx = torch.topk(q.detach().square().sum(-1), k, dim=1, largest=False).indices
        return torch.gather(q, 1, idx[..., None].expand(-1, -1, 3)) * self.inv_scale

    def forward(self, cloud: torch.Tensor, x: torch.Tensor) -> torch.Tensor:
        f = self.mlp(self.neighbours(cloud, x))
        # the pool: max with its indices where a gradient flows (training, as it was trained);
        # amax, the same values without them, in inference (a third faster in the scorer)
        return self.out(f.max(1).values if torch.is_grad_enabled() else f.amax(1))
