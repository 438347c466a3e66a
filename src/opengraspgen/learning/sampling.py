"""Sampling the generator for one prepared cloud: shared by on-generator sampling, the evaluation
and validation during training.
"""

from __future__ import annotations

import numpy as np
import torch

from opengraspgen.learning.views import (
    from_cloud,
)
from opengraspgen.model.generator import GraspGenerator
from opengraspgen.model.state import state_to_poses


@torch.no_grad()
def generate(
    model: GraspGenerator,
    points: np.ndarray,
    n: int,
    kappa: float,
    to_cloud: np.ndarray,
    seed: int,
    device: torch.device | str = "cpu",
    noise_scale: float = 1.0,
    steps: int | None = None,
) -> np.ndarray:
    """n grasps (n, 4, 4) in the original frame for one prepared cloud (N, 3) (cloud frame x kappa),
    sampled with the reverse steps' noise scaled by noise_scale, in `steps` reverse steps (None:
    the model's T; `GraspGenerator.sample`)."""
    g = torch.Generator(device=device).manual_seed(seed)
    obj = model.encode(torch.from_numpy(points)[None].to(device))
    x = model.sample(obj, torch.zeros(n, dtype=torch.long, device=device), g, noise_scale, steps)
    return from_cloud(to_cloud, state_to_poses(x, kappa, model.cfg.rotation))
