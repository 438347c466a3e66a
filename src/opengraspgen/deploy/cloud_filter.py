"""Reject generated grasps that the observed point cloud already rules out (a deploy-time filter).

GraspGen's own demos do the same before executing a grasp (`filter_colliding_grasps` against the
scene cloud): a diffusion generator puts a share of its samples slightly inside the object, and
the cloud the robot sees is enough to catch the clear cases. Two tests per grasp, both on the
cloud points only (no mesh), with the gripper's open collision boxes (docs/design.md §6):

- collision: more than `max_points_inside` cloud points lie inside the open gripper's boxes
  (palm and fingers), each box shrunk by `margin` on every side so that sensor noise on a
  surface the fingers only graze does not count;
- empty: fewer than `min_points_between` cloud points lie between the open pads (nothing to
  grip), parallel-jaw grippers only.

A partial view only shows one side of the object, so the filter catches the collisions with
the seen side; the rest is the discriminator's job. The evaluation reports the rankings with and
without it (`filtered/...` keys of reports/evaluate/metrics.json).

Cost: brute force over (grasp, box, point), chunked: 200 grasps x 2048 points in ~23 ms on 2 cores.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from opengraspgen.grippers.description import Box, GripperDescription

_CHUNK = 64  # grasps per chunk: bounds the temporary (chunk, points, 3) arrays to a few MB


@dataclass(frozen=True)
class CloudFilterParams:
    """`evaluate.cloud_filter:` in params.yaml (also the inference CLI's --cloud-filter)."""

    margin: float  # m, a point counts as inside a box only if at least this deep (sensor noise)
    max_points_inside: int  # more cloud points than this inside the open gripper = collision
    min_points_between: int  # fewer cloud points than this between the open pads = empty (0 = off)

    def validate(self) -> None:
        if self.margin < 0:
            raise ValueError(f"cloud_filter.margin must be >= 0, got {self.margin}")
        if self.max_points_inside < 0 or self.min_points_between < 0:
            raise ValueError("cloud_filter.max_points_inside and min_points_between must be >= 0")


# The defaults of params.yaml (evaluate.cloud_filter), used by the inference CLI. Chosen on the
# training objects' on-generator grasps (docs/learning.md): success among the kept grasps 0.15 ->
# 0.36, 7 % of the successful grasps dropped.
DEFAULT = CloudFilterParams(margin=0.003, max_points_inside=0, min_points_between=1)


@dataclass
class CloudFilterResult:
    keep: np.ndarray  # (G,) bool: passes both tests
    points_inside: np.ndarray  # (G,) int: cloud points inside the (shrunk) open collision boxes
    points_between: np.ndarray  # (G,) int: cloud points between the open pads (-1: not counted)


def points_in_boxes(
    points: np.ndarray, poses: np.ndarray, boxes: tuple[Box, ...], margin: float = 0.0
) -> np.ndarray:
    """(G,) int: points (N, 3) inside the union of `boxes` (gripper frame, each shrunk by
    `margin`) at each pose (G, 4, 4); points and poses in the same frame."""
    pts = np.asarray(points, dtype=np.float64)
    poses = np.asarray(poses, dtype=np.float64)
    if pts.ndim != 2 or pts.shape[1] != 3:
        raise ValueError(f"points must have shape (N, 3), got {pts.shape}")
    if poses.ndim != 3 or poses.shape[1:] != (4, 4):
        raise ValueError(f"poses must have shape (G, 4, 4), got {poses.shape}")
    lo = np.stack([np.asarray(b.lo, float) for b in boxes]) + margin  # (B, 3)
    hi = np.stack([np.asarray(b.hi, float) for b in boxes]) - margin
    out = np.zeros(len(poses), dtype=np.int64)
    pts_t = np.ascontiguousarray(pts.T)  # (3, N)
    for s in range(0, len(poses), _CHUNK):
        P = poses[s : s + _CHUNK]
        Rt = np.swapaxes(P[:, :3, :3], 1, 2)
        # gripper-frame coordinates g = R^T x - R^T t, as (C, 3, N): each axis a contiguous row
        g = np.matmul(Rt, pts_t[None])
        g -= np.matmul(Rt, P[:, :3, 3:4])
        inside = np.zeros((len(P), pts.shape[0]), dtype=bool)
        for b in range(len(lo)):
            box = (g[:, 0] > lo[b, 0]) & (g[:, 0] < hi[b, 0])
            box &= (g[:, 1] > lo[b, 1]) & (g[:, 1] < hi[b, 1])
            box &= (g[:, 2] > lo[b, 2]) & (g[:, 2] < hi[b, 2])
            inside |= box
        out[s : s + _CHUNK] = inside.sum(1)
    return out


def keep_mask(
    points_inside: np.ndarray, points_between: np.ndarray | None, p: CloudFilterParams
) -> np.ndarray:
    """(G,) bool: the filter's rule on the point counts (None: the empty test does not apply)."""
    keep = points_inside <= p.max_points_inside
    if points_between is not None and p.min_points_between > 0:
        keep &= points_between >= p.min_points_between
    return keep


def filter_grasps(
    points: np.ndarray, poses: np.ndarray, gripper: GripperDescription, p: CloudFilterParams
) -> CloudFilterResult:
    """Which grasps (G, 4, 4) survive the cloud tests against the observed points (N, 3)."""
    p.validate()
    inside = points_in_boxes(points, poses, gripper.open_collision_boxes(), p.margin)
    between = None
    if gripper.kind == "parallel_jaw" and p.min_points_between > 0:
        between = points_in_boxes(points, poses, (gripper.closing_region(),))
    keep = keep_mask(inside, between, p)
    return CloudFilterResult(
        keep, inside, np.full(len(poses), -1, dtype=np.int64) if between is None else between
    )
