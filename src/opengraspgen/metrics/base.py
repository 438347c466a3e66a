"""The shared pieces of the metrics: the symmetry type, one object's evaluation inputs (`ObjectEval`), input checks."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Literal

import numpy as np

# Rotational symmetry of the gripper about its approach axis (module doc, "Grasp distance"):
# False none, True a 180 degree flip (parallel jaw), "axial" any roll (round suction cup).
Symmetry = bool | Literal["axial"]

_RZ_PI = np.diag([-1.0, -1.0, 1.0])

Curve = dict[str, np.ndarray]


def _as_poses(x: Any, name: str) -> np.ndarray:
    a = np.asarray(x, dtype=np.float64)
    if a.size == 0:
        return np.zeros((0, 4, 4))
    if a.ndim != 3 or a.shape[1:] != (4, 4):
        raise ValueError(f"{name} must have shape (N, 4, 4), got {a.shape}")
    return a


def _as_rng(rng: np.random.Generator | int | None) -> np.random.Generator:
    if isinstance(rng, np.random.Generator):
        return rng
    return np.random.default_rng(0 if rng is None else rng)


@dataclass(frozen=True)
class ObjectEval:
    """One held-out object: generated grasps with their simulated outcome, and the ground truth."""

    object_id: str
    poses: np.ndarray  # (G, 4, 4) generated grasps
    success: np.ndarray  # (G,) bool, simulated outcome of each generated grasp
    gt_positives: np.ndarray  # (P, 4, 4) ground-truth positive grasps

    def __post_init__(self) -> None:
        poses = _as_poses(self.poses, "poses")
        success = np.asarray(self.success, dtype=bool).reshape(-1)
        if success.shape != (len(poses),):
            raise ValueError(f"success has {success.size} entries for {len(poses)} poses")
        object.__setattr__(self, "poses", poses)
        object.__setattr__(self, "success", success)
        object.__setattr__(self, "gt_positives", _as_poses(self.gt_positives, "gt_positives"))

    @property
    def n_grasps(self) -> int:
        return len(self.poses)

    @property
    def n_gt(self) -> int:
        return len(self.gt_positives)
