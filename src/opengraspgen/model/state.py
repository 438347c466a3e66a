"""The generator's state vector and the frames around it (docs/design.md §2, §12).

A grasp enters the networks as x = [kappa * t, omega / pi] in R^6, where (R, t) is the grasp pose
in the *cloud frame* (the object mesh frame shifted so that the point cloud's mean is the origin,
possibly rotated by augmentation) and omega = log(R) is the rotation vector (|omega| <= pi, so
omega / pi lies in the unit ball). The point cloud is multiplied by the same kappa.

Everything here is a pure function in NumPy (data preparation) or torch (the sampling loop).
"""

from __future__ import annotations

import math

import numpy as np
import torch

from opengraspgen import se3


def poses_to_state(poses: np.ndarray, kappa: float) -> np.ndarray:
    """(G, 4, 4) poses in the cloud frame -> (G, 6) float32 states [kappa t, omega / pi]."""
    poses = np.asarray(poses, dtype=np.float64)
    t = poses[:, :3, 3] * kappa
    w = se3.so3_log(poses[:, :3, :3]) / math.pi
    return np.concatenate([t, w], 1).astype(np.float32)


def state_to_poses(x: np.ndarray | torch.Tensor, kappa: float) -> np.ndarray:
    """(G, 6) states -> (G, 4, 4) float64 poses in the cloud frame."""
    if isinstance(x, torch.Tensor):
        x = x.detach().cpu().numpy()
    x = np.asarray(x, dtype=np.float64)
    return se3.make_pose(se3.so3_exp(x[:, 3:] * math.pi), x[:, :3] / kappa)


def apply_transform(
    T: np.ndarray, points: np.ndarray | None = None, poses: np.ndarray | None = None
):
    """Move points (N, 3) and/or poses (G, 4, 4) by the 4x4 transform T (either may be None)."""
    p = None if points is None else (np.asarray(points, np.float64) @ T[:3, :3].T + T[:3, 3])
    g = None if poses is None else T[None] @ np.asarray(poses, np.float64)
    return p, g
