"""Correct generated grasps against the observed point cloud before they are ranked.

A diffusion generator's grasp is often nearly right: the jaw is around the object but a little
too deep (the open gripper starts inside it) or off-centre (one pad touches first and pushes the
object away). Both are visible in the cloud the robot sees, and both have a one-line geometric
fix in the gripper's own frame (+z approach, fingers closing along +-x, docs/conventions.md):

1. **Centre** (parallel jaw): shift the grasp along its closing axis so the cloud points between
   the open pads (the closing region, docs/design.md §6) lie midway between them:
   ``t += R[:, 0] * (min x + max x) / 2`` over those points, when at least `min_points_between`
   are there. The shift is at most `max_shift`.
2. **Back off**: move the grasp back along its approach axis, ``t -= R[:, 2] * d``, by the
   smallest ``d`` in ``0, step, 2 step, ... <= max_backoff`` at which no cloud point lies in the
   open gripper's collision boxes (each shrunk by `margin`, as in `cloud_filter`) and at least
   `min_points_between` points still lie between the pads. A grasp with no such ``d`` is not
   backed off (``clear`` False; its centring stays): the filter or the ranking deals with it.

Only the translation changes, so a grasp keeps the orientation the generator chose. The same
geometry (boxes, margin) as `opengraspgen.deploy.cloud_filter`, so a refined grasp passes the filter's
collision test whenever ``clear`` is True. For suction grippers the grasp is returned unchanged.
Cost: one pass over (grasps, points) in chunks, the retreats as index intervals (measured in
`make bench-infer`: `infer_refined_ms_median` against `infer_ms_median`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from opengraspgen.grippers.description import Box, GripperDescription

_CHUNK = 64  # grasps per chunk: bounds the (chunk, points, 3) temporaries to ~3 MB


@dataclass(frozen=True)
class RefineParams:
    """`evaluate.refine:` in params.yaml (also the inference CLI's --refine)."""

    centre: bool  # shift along the closing axis onto the points between the pads
    max_shift: float  # m, largest centring shift
    max_backoff: float  # m, largest retreat along the approach axis
    step: float  # m, retreat increments tried
    margin: float  # m, a point counts as inside a box only this deep (as cloud_filter.margin)
    min_points_between: int  # points that must stay between the pads (centring needs as many)

    def validate(self) -> None:
        if self.max_shift < 0 or self.max_backoff < 0 or self.margin < 0:
            raise ValueError("refine.max_shift, max_backoff and margin must be >= 0")
        if self.step <= 0:
            raise ValueError(f"refine.step must be > 0, got {self.step}")
        if self.min_points_between < 1:
            raise ValueError("refine.min_points_between must be >= 1")

    @property
    def offsets(self) -> np.ndarray:
        """The retreats tried, smallest first (m)."""
        return np.arange(int(np.floor(self.max_backoff / self.step + 1e-9)) + 1) * self.step


# The defaults of params.yaml (evaluate.refine), used by the inference CLI.
DEFAULT = RefineParams(
    centre=True, max_shift=0.02, max_backoff=0.03, step=0.002, margin=0.003, min_points_between=1
)


@dataclass
class RefineResult:
    poses: np.ndarray  # (G, 4, 4) refined grasps, same frame as the input
    shift: np.ndarray  # (G,) m, centring shift along the closing axis (+x of the grasp)
    backoff: np.ndarray  # (G,) m, retreat along the approach axis
    clear: (
        np.ndarray
    )  # (G,) bool: a retreat <= max_backoff frees the gripper and keeps points between the pads


def _in_box_xy(g: np.ndarray, box: Box, margin: float) -> np.ndarray:
    """(C, N) bool: points (C, N, 3) inside the box's x-y footprint (shrunk by margin)."""
    lo, hi = np.asarray(box.lo) + margin, np.asarray(box.hi) - margin
    return (g[..., 0] > lo[0]) & (g[..., 0] < hi[0]) & (g[..., 1] > lo[1]) & (g[..., 1] < hi[1])


def _counts_at_offsets(
    g: np.ndarray, boxes: tuple[Box, ...], offsets: np.ndarray, margin: float
) -> np.ndarray:
    """(C, K) int: for each grasp and retreat d of `offsets` (K,), evenly spaced from 0, the
    points (C, N, 3, gripper frame; a point's z becomes z + d) inside each of `boxes` (shrunk by
    margin), summed over the boxes: zero exactly when no point is inside any box. A point in a
    box's x-y footprint is inside it for the d strictly between lo_z - z and hi_z - z, an index
    interval on the grid, added with a difference array: the cost grows with the footprint
    points, not with points x offsets."""
    C, K = g.shape[0], len(offsets)
    step = offsets[1] - offsets[0] if K > 1 else 1.0
    diff = np.zeros((C, K + 1), dtype=np.int64)
    for box in boxes:
        c, n = np.nonzero(_in_box_xy(g, box, margin))
        z = g[c, n, 2]
        k_lo = np.floor((box.lo[2] + margin - z) / step).astype(np.int64) + 1
        k_hi = np.ceil((box.hi[2] - margin - z) / step).astype(np.int64) - 1
        k_lo, k_hi = np.maximum(k_lo, 0), np.minimum(k_hi, K - 1)
        ok = k_lo <= k_hi
        np.add.at(diff, (c[ok], k_lo[ok]), 1)
        np.add.at(diff, (c[ok], k_hi[ok] + 1), -1)
    return np.cumsum(diff, 1)[:, :K]


def refine_grasps(
    points: np.ndarray, poses: np.ndarray, gripper: GripperDescription, p: RefineParams
) -> RefineResult:
    """Centre and back off grasps (G, 4, 4) against the observed points (N, 3), same frame."""
    p.validate()
    pts = np.asarray(points, dtype=np.float64)
    out = np.array(poses, dtype=np.float64, copy=True)
    G = len(out)
    shift, backoff, clear = np.zeros(G), np.zeros(G), np.zeros(G, dtype=bool)
    if gripper.kind != "parallel_jaw" or G == 0 or len(pts) == 0:
        return RefineResult(out, shift, backoff, clear)
    boxes, between = gripper.open_collision_boxes(), gripper.closing_region()
    offsets = p.offsets
    for s in range(0, G, _CHUNK):
        P = out[s : s + _CHUNK]
        R, t = P[:, :3, :3], P[:, :3, 3]
        g = np.matmul(pts[None] - t[:, None], R)  # rows (x - t)^T R: the gripper frame
        if p.centre:
            inb = _in_box_xy(g, between, 0.0) & (g[..., 2] > between.lo[2])
            inb &= g[..., 2] < between.hi[2]
            found = inb.sum(1) >= p.min_points_between
            lo = np.where(inb, g[..., 0], np.inf).min(1)
            hi = np.where(inb, g[..., 0], -np.inf).max(1)
            c = np.where(found, (np.where(found, lo, 0.0) + np.where(found, hi, 0.0)) / 2, 0.0)
            c = np.clip(c, -p.max_shift, p.max_shift)
            g[..., 0] -= c[:, None]
            t = t + R[:, :, 0] * c[:, None]
            shift[s : s + len(P)] = c
        hit = _counts_at_offsets(g, boxes, offsets, p.margin)  # (C, K)
        held = _counts_at_offsets(g, (between,), offsets, 0.0)
        ok = (hit == 0) & (held >= p.min_points_between)
        first = np.where(ok.any(1), ok.argmax(1), -1)
        d = np.where(first >= 0, offsets[np.maximum(first, 0)], 0.0)
        out[s : s + len(P), :3, 3] = t - R[:, :, 2] * d[:, None]
        backoff[s : s + len(P)], clear[s : s + len(P)] = d, first >= 0
    return RefineResult(out, shift, backoff, clear)
