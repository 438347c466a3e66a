"""Object encoders: a point cloud (B, N, 3) -> one embedding per object (B, out_dim).

The generator and the discriminator condition on this embedding; it is computed once per object
and shared by all its grasps. Clouds arrive centred on their mean and multiplied by kappa (~3-4),
so lengths in the configs are in kappa-scaled units.

Two kinds, both plain PyTorch (CPU and GPU, no custom ops):
- "pointnet2": PointNet++ SSG (`pointnet2.py`).
- "ptv3": a Point Transformer V3 style serialised-attention encoder (`ptv3.py`).

Configs are frozen dataclasses without field defaults (params.yaml supplies every key; the
`DEFAULT_*` constants are the reference values). Both sub-configs are always present, the one
not selected by `kind` is ignored. They round-trip through plain dicts / JSON:
`encoder_config_from_dict(json.loads(json.dumps(dataclasses.asdict(cfg)))) == cfg`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Literal

from torch import nn

from opengraspgen.config import from_dict
from opengraspgen.model.pointnet2 import DEFAULT_POINTNET2_CONFIG, PointNet2Config, PointNet2Encoder
from opengraspgen.model.ptv3 import DEFAULT_PTV3_CONFIG, PTv3Config, PTv3Encoder

EncoderKind = Literal["pointnet2", "ptv3"]


@dataclass(frozen=True)
class EncoderConfig:
    kind: EncoderKind
    pointnet2: PointNet2Config | None = None  # needed when kind is pointnet2
    ptv3: PTv3Config | None = None  # needed when kind is ptv3

    @property
    def active(self) -> PointNet2Config | PTv3Config:
        """The block of the chosen kind."""
        return self.pointnet2 if self.kind == "pointnet2" else self.ptv3

    @property
    def out_dim(self) -> int:
        return self.active.out_dim

    def validate(self) -> None:
        if self.kind not in ("pointnet2", "ptv3"):
            raise ValueError(f"encoder kind must be 'pointnet2' or 'ptv3', got {self.kind!r}")
        if self.active is None:
            raise ValueError(f"encoder kind {self.kind!r} needs its `{self.kind}:` block")
        for block in (
            self.pointnet2,
            self.ptv3,
        ):  # a block written for the other kind is still checked
            if block is not None:
                block.validate()


DEFAULT_ENCODER_CONFIG = EncoderConfig(
    kind="pointnet2", pointnet2=DEFAULT_POINTNET2_CONFIG, ptv3=DEFAULT_PTV3_CONFIG
)


def encoder_config_from_dict(d: dict[str, Any]) -> EncoderConfig:
    """Strictly rebuild an EncoderConfig from `dataclasses.asdict` output (e.g. after JSON)."""
    return from_dict(EncoderConfig, d, "encoder")


def build_encoder(cfg: EncoderConfig) -> nn.Module:
    """The encoder selected by cfg.kind: forward (B, N, 3) -> (B, out_dim); has `.out_dim`."""
    cfg.validate()
    if cfg.kind == "pointnet2":
        return PointNet2Encoder(cfg.pointnet2)
    return PTv3Encoder(cfg.ptv3)


__all__ = [
    "DEFAULT_ENCODER_CONFIG",
    "DEFAULT_POINTNET2_CONFIG",
    "DEFAULT_PTV3_CONFIG",
    "EncoderConfig",
    "EncoderKind",
    "PTv3Config",
    "PTv3Encoder",
    "PointNet2Config",
    "PointNet2Encoder",
    "build_encoder",
    "encoder_config_from_dict",
]
