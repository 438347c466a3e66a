"""Turn generated grasps about their approach axis until the jaws close along the surface normals.

The generator places the jaw well (its TCP lies within 1 cm of a labelled positive for most
grasps) but closes it a median 23-26 deg off the nearest positive's closing axis
(docs/learning.md). A parallel jaw holds by friction at two contacts, and the contacts hold best
where the surface normal is parallel to the closing direction (the antipodal condition of
Nguyen 1988; ACRONYM's sampler draws its candidates that way, opengraspgen.labels.sampler). The
observed cloud shows the normals there, so the error can be read off it:

1. The cloud's normals (sign-free): the smallest principal axis of each point's `k_normals`
   nearest neighbours (`estimate_normals`, the PCA normal of Hoppe et al. 1992).
2. For each yaw ``theta`` in ``0, +-step, +-2 step, ... <= max_yaw`` the grasp is turned about
   its approach axis (+z of the gripper frame) through its TCP (`grasp_center`): the TCP and the
   approach stay where the generator put them, only the closing axis turns. The points between
   the open pads (the closing region, docs/design.md §6) are found in the turned frame; the
   contact bands are those within `contact_band` of the smallest and of the largest closing
   coordinate (where each pad will touch first). The yaw's score is the worse band's mean
   ``|n . x|``, x the turned closing axis: 1 when both contacts are antipodal.
3. The grasp takes the best-scoring yaw; ties keep the smallest turn, and a yaw with fewer than
   `min_points_between` points between the pads, or with an empty band, is never chosen, so a
   grasp with nothing to align keeps its orientation (``theta`` 0).

`refine.refine_grasps` (centre, back off) then works on the turned grasp. For suction grippers
the grasps are returned unchanged. Cost: (grasps x yaws x points) point tests, in chunks;
`python -m experiments.align` measures it and what it does to simulated success.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from opengraspgen.grippers.description import GripperDescription

_CHUNK = 64  # grasps per chunk: bounds the (chunk, points) temporaries


@dataclass(frozen=True)
class AlignParams:
    max_yaw: float  # rad, largest turn about the approach axis tried
    yaw_step: float  # rad, spacing of the turns tried
    contact_band: float  # m, depth of each contact band from the extreme closing coordinate
    k_normals: int  # neighbours of the PCA normal
    min_points_between: int  # points that must lie between the pads for a yaw to count

    def validate(self) -> None:
        if self.max_yaw < 0 or self.yaw_step <= 0:
            raise ValueError("align.max_yaw must be >= 0 and align.yaw_step > 0")
        if self.contact_band <= 0:
            raise ValueError(f"align.contact_band must be > 0 m, got {self.contact_band}")
        if self.k_normals < 3:
            raise ValueError(f"align.k_normals must be >= 3, got {self.k_normals}")
        if self.min_points_between < 1:
            raise ValueError("align.min_points_between must be >= 1")

    @property
    def yaws(self) -> np.ndarray:
        """The turns tried, smallest |theta| first (0, +step, -step, +2 step, ...), rad."""
        n = int(np.floor(self.max_yaw / self.yaw_step + 1e-9))
        k = np.arange(1, n + 1) * self.yaw_step
        return np.concatenate([[0.0], np.stack([k, -k], 1).ravel()])


DEFAULT = AlignParams(
    max_yaw=np.deg2rad(45.0),
    yaw_step=np.deg2rad(5.0),
    contact_band=0.004,
    k_normals=16,
    min_points_between=5,
)


@dataclass
class AlignResult:
    poses: np.ndarray  # (G, 4, 4) turned grasps, same frame as the input
    yaw: np.ndarray  # (G,) rad, the turn about the approach axis each grasp took
    score_before: np.ndarray  # (G,) antipodal score at yaw 0 (nan: nothing between the pads)
    score_after: np.ndarray  # (G,) antipodal score at the chosen yaw


def estimate_normals(points: np.ndarray, k: int) -> np.ndarray:
    """(N, 3) unit normals, sign arbitrary: the eigenvector of the smallest eigenvalue of the
    covariance of each point's k nearest neighbours (itself included)."""
    pts = np.asarray(points, dtype=np.float64)
    if len(pts) < 3:
        return np.zeros_like(pts)
    k = min(k, len(pts))
    _, idx = cKDTree(pts).query(pts, k=k)
    nb = pts[idx] - pts[idx].mean(1, keepdims=True)  # (N, k, 3)
    _, vecs = np.linalg.eigh(np.einsum("nki,nkj->nij", nb, nb))
    return vecs[:, :, 0]


def _rot_z(theta: float) -> np.ndarray:
    c, s = np.cos(theta), np.sin(theta)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _scores(
    g: np.ndarray,
    n: np.ndarray,
    valid: np.ndarray,
    yaws: np.ndarray,
    lo: np.ndarray,
    hi: np.ndarray,
    band: float,
    min_pts: int,
) -> np.ndarray:
    """(C, K) antipodal score of grasps at each yaw (K,): the points g (C, M, 3), in the gripper
    frame with its origin at the TCP, of which valid (C, M) are real, with normals n (C, M, 3).
    The score is the min over the two contact bands of the mean |n_x| in the turned frame; nan
    where it is undefined. lo / hi: the closing region, relative to the TCP."""
    cs, sn = np.cos(yaws)[None, :, None], np.sin(yaws)[None, :, None]
    gx, gy, gz = (g[:, None, :, i] for i in range(3))  # (C, 1, M)
    x = gx * cs + gy * sn  # the turned frame's coordinates (C, K, M): row vector times Rz
    y = gy * cs - gx * sn
    inb = valid[:, None] & (gz > lo[2]) & (gz < hi[2])
    inb = inb & (x > lo[0]) & (x < hi[0]) & (y > lo[1]) & (y < hi[1])
    nx = np.abs(n[:, None, :, 0] * cs + n[:, None, :, 1] * sn)
    xmin = np.where(inb, x, np.inf).min(2, keepdims=True)
    xmax = np.where(inb, x, -np.inf).max(2, keepdims=True)
    out = None
    for side in (inb & (x <= xmin + band), inb & (x >= xmax - band)):
        cnt = side.sum(2)
        mean = np.where(cnt > 0, (nx * side).sum(2) / np.maximum(cnt, 1), np.nan)
        out = mean if out is None else np.minimum(out, mean)  # nan if either band is empty
    return np.where(inb.sum(2) >= min_pts, out, np.nan)


def align_grasps(
    points: np.ndarray,
    poses: np.ndarray,
    gripper: GripperDescription,
    p: AlignParams,
    normals: np.ndarray | None = None,
) -> AlignResult:
    """Turn grasps (G, 4, 4) about their approach axes so both contacts face the closing axis,
    against the observed points (N, 3) in the same frame (normals: (N, 3), estimated if None)."""
    p.validate()
    pts = np.asarray(points, dtype=np.float64)
    out = np.array(poses, dtype=np.float64, copy=True)
    G = len(out)
    yaw = np.zeros(G)
    before, after = np.full(G, np.nan), np.full(G, np.nan)
    if gripper.kind != "parallel_jaw" or G == 0 or len(pts) < 3:
        return AlignResult(out, yaw, before, after)
    nrm = estimate_normals(pts, p.k_normals) if normals is None else np.asarray(normals, float)
    region = gripper.closing_region()
    lo, hi = np.asarray(region.lo), np.asarray(region.hi)
    c = np.asarray(gripper.grasp_center, dtype=np.float64)
    yaws = p.yaws
    half = np.maximum(np.abs(lo - c), np.abs(hi - c))
    reach = float(np.hypot(half[0], half[1])) * 1.01  # the region's corner from the TCP axis
    for s in range(0, G, _CHUNK):
        P = out[s : s + _CHUNK]
        R, t = P[:, :3, :3], P[:, :3, 3]
        g = np.matmul(pts[None] - t[:, None], R) - c  # gripper frame, origin at the TCP
        # only points the region can reach at some yaw: its z slab, within its radius of the axis
        near = (g[..., 2] > lo[2] - c[2]) & (g[..., 2] < hi[2] - c[2])
        near &= np.hypot(g[..., 0], g[..., 1]) < reach
        m = max(int(near.sum(1).max()), 1)
        order = np.argsort(~near, axis=1, kind="stable")[:, :m]  # (C, m): the near points first
        valid = np.take_along_axis(near, order, 1)
        g = np.take_along_axis(g, order[..., None], 1)
        n = np.matmul(nrm[order], R)
        sc = _scores(g, n, valid, yaws, lo - c, hi - c, p.contact_band, p.min_points_between)
        best = np.argmax(np.where(np.isnan(sc), -np.inf, sc), 1)  # first max: smallest turn
        best = np.where(np.isnan(sc).all(1), 0, best)
        th = yaws[best]
        Rz = np.stack([_rot_z(a) for a in th])
        R2 = R @ Rz
        out[s : s + len(P), :3, :3] = R2
        out[s : s + len(P), :3, 3] = t + R @ c - R2 @ c
        rows = np.arange(len(P))
        yaw[s : s + len(P)] = th
        before[s : s + len(P)], after[s : s + len(P)] = sc[:, 0], sc[rows, best]
    return AlignResult(out, yaw, before, after)
