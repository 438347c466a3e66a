"""Pairwise grasp distances and the coverage matrix (definitions in `opengraspgen.metrics`)."""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from opengraspgen.metrics.base import _RZ_PI, ObjectEval, Symmetry, _as_poses

# Pairs evaluated per chunk of the (G, P) matrices: bounds the float temporaries to ~25 MB.
_CHUNK_PAIRS = 1 << 20
from opengraspgen.se3 import rotation_angle


def _pair_traces(Ra: np.ndarray, Rb: np.ndarray, symmetric: Symmetry) -> np.ndarray:
    """tr(Ra_i^T Rb_j) for all pairs (A, B); with symmetric, the larger of it and the flipped one.

    tr(Ra^T Rb) = sum_k <Ra[:, k], Rb[:, k]>, and Rb Rz(pi) negates Rb's x and y columns, so the
    flipped trace is 2 <Ra[:, 2], Rb[:, 2]> - tr. The smaller angle has the larger trace.
    "axial": the trace of the smallest rotation between the z axes, 1 + 2 <Ra[:, 2], Rb[:, 2]>.
    """
    if symmetric == "axial":
        return 1.0 + 2.0 * (Ra[:, :, 2] @ Rb[:, :, 2].T)
    tr = Ra.reshape(len(Ra), 9) @ Rb.reshape(len(Rb), 9).T
    if symmetric:
        cz = Ra[:, :, 2] @ Rb[:, :, 2].T
        tr = np.maximum(tr, 2.0 * cz - tr)
    return tr


def _pair_angles(Ra: np.ndarray, Rb: np.ndarray, symmetric: Symmetry) -> np.ndarray:
    """Angles (A, B) from traces: accurate to ~1e-8 rad near 0, which is fine for matching."""
    return np.arccos(np.clip((_pair_traces(Ra, Rb, symmetric) - 1.0) / 2.0, -1.0, 1.0))


def _matched_angles(Ra: np.ndarray, Rb: np.ndarray, symmetric: Symmetry) -> np.ndarray:
    """Accurate angle between Ra[k] and Rb[k] (via the SO(3) log), shape (K,)."""
    if symmetric == "axial":  # angle between the z axes, accurate near 0 and pi
        za, zb = Ra[..., :, 2], Rb[..., :, 2]
        return np.arctan2(
            np.linalg.norm(np.cross(za, zb), axis=-1), np.einsum("...i,...i->...", za, zb)
        )
    rel = np.swapaxes(Ra, -1, -2) @ Rb
    ang = rotation_angle(rel)
    if symmetric:
        ang = np.minimum(ang, rotation_angle(rel @ _RZ_PI))
    return ang


def coverage_matrix(
    gen_poses: np.ndarray,
    gt_poses: np.ndarray,
    trans_radius: float = 0.01,
    rot_radius: float | None = None,
    symmetric: Symmetry = True,
) -> np.ndarray:
    """(G, P) bool: C[i, j] iff ||t_i - t_j|| < trans_radius (and angle < rot_radius if given)."""
    gen = _as_poses(gen_poses, "gen_poses")
    gt = _as_poses(gt_poses, "gt_poses")
    G, P = len(gen), len(gt)
    out = np.zeros((G, P), dtype=bool)
    if G == 0 or P == 0:
        return out
    tg, tp = gen[:, :3, 3], gt[:, :3, 3]
    Rg, Rp = gen[:, :3, :3], gt[:, :3, :3]
    r2 = float(trans_radius) ** 2
    # angle < r  <=>  cos(angle) > cos(r)  <=>  trace > 1 + 2 cos(r)   (r in [0, pi])
    tr_min = None if rot_radius is None else 1.0 + 2.0 * math.cos(min(float(rot_radius), math.pi))
    step = max(1, _CHUNK_PAIRS // P)
    for a in range(0, G, step):
        b = min(G, a + step)
        d = tg[a:b, None, :] - tp[None, :, :]
        c = np.einsum("gpk,gpk->gp", d, d) < r2
        if tr_min is not None:
            c &= _pair_traces(Rg[a:b], Rp, symmetric) > tr_min
        out[a:b] = c
    return out


def object_coverage_matrices(
    objects: Sequence[ObjectEval],
    trans_radius: float = 0.01,
    rot_radius: float | None = None,
    symmetric: Symmetry = True,
) -> list[np.ndarray]:
    """:func:`coverage_matrix` of every object (compute once, reuse across rankings)."""
    return [
        coverage_matrix(o.poses, o.gt_positives, trans_radius, rot_radius, symmetric)
        for o in objects
    ]
