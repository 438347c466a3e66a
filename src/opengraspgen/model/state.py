"""The generator's state vector and the frames around it (docs/design.md §2, §12).

A grasp enters the networks as x = [kappa * t, r], where (R, t) is the grasp pose in the *cloud
frame* (the object mesh frame shifted so that the point cloud's mean is the origin, possibly
rotated by augmentation) and r encodes R in one of two ways (`Rotation`):

- "axis_angle" (R^3; the discriminator's input, and the generator's by default): r = omega / pi
  with omega = log(R), |omega| <= pi, so r lies in the unit ball. The map has a cut: R and a
  rotation by 2 pi - theta about the opposite axis are neighbours on SO(3) but sit at r and
  about -r, so a mode of grasps near |omega| = pi is split across the ball.
- "6d" (R^6; Zhou et al. 2019, "On the continuity of rotation representations"): r = the closing
  axis R e_x followed by the approach axis R e_z, each a unit vector. It is continuous on SO(3); any
  6 numbers map back to a rotation by Gram-Schmidt (`six_d_to_rotation`), approach first, so
  the approach the network predicts is kept exactly and the closing axis is made orthogonal to it.

The point cloud is multiplied by the same kappa. Everything here is a pure function in NumPy
(data preparation) or torch (the sampling loop).
"""

from __future__ import annotations

import math
from typing import Literal

import numpy as np
import torch

from opengraspgen import se3

Rotation = Literal["axis_angle", "6d"]
ROTATION_DIM: dict[str, int] = {"axis_angle": 3, "6d": 6}


def state_dim(rotation: Rotation = "axis_angle") -> int:
    """Length of a state: 3 translation numbers plus the rotation's."""
    return 3 + ROTATION_DIM[rotation]


def six_d_to_rotation(r: np.ndarray) -> np.ndarray:
    """(G, 6) [closing axis, approach axis] (any scale) -> (G, 3, 3) rotations, by Gram-Schmidt
    from the approach axis: z = a / |a|, x = c - (c . z) z normalised, y = z cross x."""
    r = np.asarray(r, dtype=np.float64)
    c, a = r[:, :3], r[:, 3:]
    z = a / np.maximum(np.linalg.norm(a, axis=1, keepdims=True), 1e-12)
    x = c - np.sum(c * z, axis=1, keepdims=True) * z
    bad = np.linalg.norm(x, axis=1) < 1e-9  # closing parallel to approach: any orthogonal axis
    if bad.any():
        helper = np.where(np.abs(z[bad, :1]) < 0.9, [[1.0, 0, 0]], [[0, 1.0, 0]])
        x[bad] = helper - np.sum(helper * z[bad], axis=1, keepdims=True) * z[bad]
    x /= np.linalg.norm(x, axis=1, keepdims=True)
    return np.stack([x, np.cross(z, x), z], axis=2)


def poses_to_state(
    poses: np.ndarray, kappa: float, rotation: Rotation = "axis_angle"
) -> np.ndarray:
    """(G, 4, 4) poses in the cloud frame -> (G, state_dim) float32 states [kappa t, r]."""
    poses = np.asarray(poses, dtype=np.float64)
    t = poses[:, :3, 3] * kappa
    if rotation == "axis_angle":
        r = se3.so3_log(poses[:, :3, :3]) / math.pi
    else:
        r = np.concatenate([poses[:, :3, 0], poses[:, :3, 2]], 1)
    return np.concatenate([t, r], 1).astype(np.float32)


def state_to_poses(
    x: np.ndarray | torch.Tensor, kappa: float, rotation: Rotation = "axis_angle"
) -> np.ndarray:
    """(G, state_dim) states -> (G, 4, 4) float64 poses in the cloud frame."""
    if isinstance(x, torch.Tensor):
        x = x.detach().cpu().numpy()
    x = np.asarray(x, dtype=np.float64)
    if x.shape[1] != state_dim(rotation):
        raise ValueError(f"{rotation} states have {state_dim(rotation)} numbers, got {x.shape[1]}")
    R = se3.so3_exp(x[:, 3:] * math.pi) if rotation == "axis_angle" else six_d_to_rotation(x[:, 3:])
    return se3.make_pose(R, x[:, :3] / kappa)


def apply_transform(
    T: np.ndarray, points: np.ndarray | None = None, poses: np.ndarray | None = None
):
    """Move points (N, 3) and/or poses (G, 4, 4) by the 4x4 transform T (either may be None)."""
    p = None if points is None else (np.asarray(points, np.float64) @ T[:3, :3].T + T[:3, 3])
    g = None if poses is None else T[None] @ np.asarray(poses, np.float64)
    return p, g
