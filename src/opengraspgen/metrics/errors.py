"""Top-k precision, ROC AUC, EMD, nearest and axis errors (definitions in `opengraspgen.metrics`)."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence

import numpy as np
from scipy.optimize import linear_sum_assignment
from scipy.spatial import cKDTree
from scipy.stats import rankdata

from opengraspgen.metrics.base import ObjectEval, Symmetry, _as_poses, _as_rng
from opengraspgen.metrics.coverage import _matched_angles, _pair_angles
from opengraspgen.metrics.curves import _check_scores


def top_k_precision(objects: Sequence[ObjectEval], scores: Sequence[np.ndarray], k: int) -> float:
    """Mean over objects (with grasps) of the success rate of each object's k top-scored grasps."""
    if k < 1:
        raise ValueError("k must be >= 1")
    scores = _check_scores(objects, scores)
    rates = [
        float(o.success[np.argsort(-s, kind="stable")[:k]].mean())
        for o, s in zip(objects, scores)
        if o.n_grasps
    ]
    return float(np.mean(rates)) if rates else math.nan


def roc_auc(success: np.ndarray, scores: np.ndarray) -> float:
    """P(score of a random success > score of a random failure), ties 1/2 (module doc); NaN
    without both outcomes."""
    y = np.asarray(success, dtype=bool).reshape(-1)
    s = np.asarray(scores, dtype=np.float64).reshape(-1)
    if s.shape != y.shape:
        raise ValueError(f"{s.size} scores for {y.size} outcomes")
    n1, n0 = int(y.sum()), int((~y).sum())
    if not n1 or not n0:
        return math.nan
    ranks = rankdata(s)  # 1-based, ties share their average rank
    return float((ranks[y].sum() - n1 * (n1 + 1) / 2) / (n1 * n0))


def mean_roc_auc(objects: Sequence[ObjectEval], scores: Sequence[np.ndarray]) -> float:
    """Mean per-object ROC AUC over the objects with both outcomes (module doc)."""
    scores = _check_scores(objects, scores)
    vals = [roc_auc(o.success, s) for o, s in zip(objects, scores)]
    vals = [v for v in vals if math.isfinite(v)]
    return float(np.mean(vals)) if vals else math.nan


def emd(
    gen_poses: np.ndarray,
    gt_poses: np.ndarray,
    n: int = 500,
    repeats: int = 5,
    rng: np.random.Generator | int | None = 0,
    symmetric: Symmetry = True,
) -> float:
    """Mean optimally-matched cost ||dt|| + angle between size-m subsamples (module doc)."""
    gen = _as_poses(gen_poses, "gen_poses")
    gt = _as_poses(gt_poses, "gt_poses")
    G, P = len(gen), len(gt)
    if G == 0 or P == 0:
        return math.nan
    rng = _as_rng(rng)
    m = min(int(n), G, P)
    draws = 1 if (m == G and m == P) else max(1, int(repeats))
    costs = []
    for _ in range(draws):
        a = gen if m == G else gen[rng.choice(G, m, replace=False)]
        b = gt if m == P else gt[rng.choice(P, m, replace=False)]
        dt = np.linalg.norm(a[:, None, :3, 3] - b[None, :, :3, 3], axis=-1)
        cost = dt + _pair_angles(a[:, :3, :3], b[:, :3, :3], symmetric)
        r, c = linear_sum_assignment(cost)
        # re-evaluate the matched pairs accurately (the trace-based angle is ~1e-8 near 0)
        matched = np.linalg.norm(a[r, :3, 3] - b[c, :3, 3], axis=-1) + _matched_angles(
            a[r, :3, :3], b[c, :3, :3], symmetric
        )
        costs.append(float(matched.mean()))
    return float(np.mean(costs))


def nearest_errors(
    gen_poses: np.ndarray, gt_poses: np.ndarray, symmetric: Symmetry = True
) -> tuple[np.ndarray, np.ndarray]:
    """(trans_err, rot_err) (G,): distance to the translation-nearest gt and the angle to it."""
    gen = _as_poses(gen_poses, "gen_poses")
    gt = _as_poses(gt_poses, "gt_poses")
    if len(gt) == 0:
        return np.full(len(gen), np.nan), np.full(len(gen), np.nan)
    if len(gen) == 0:
        return np.zeros(0), np.zeros(0)
    d, j = cKDTree(gt[:, :3, 3]).query(gen[:, :3, 3], k=1)
    rot = _matched_angles(gen[:, :3, :3], gt[j, :3, :3], symmetric)
    return np.asarray(d, dtype=np.float64), rot


def nearest_error_summary(
    gen_poses: np.ndarray, gt_poses: np.ndarray, symmetric: Symmetry = True
) -> dict[str, float]:
    """{"trans_err_mean", "rot_err_mean"} of :func:`nearest_errors` (NaN if either set empty)."""
    t, r = nearest_errors(gen_poses, gt_poses, symmetric)
    if t.size == 0 or not np.all(np.isfinite(t)):
        return {"trans_err_mean": math.nan, "rot_err_mean": math.nan}
    return {"trans_err_mean": float(t.mean()), "rot_err_mean": float(r.mean())}


def tcp_points(poses: np.ndarray, tcp: np.ndarray) -> np.ndarray:
    """(G, 3) TCPs of (G, 4, 4) grasp poses; tcp (3,) is the gripper's grasp centre in its frame."""
    return poses[:, :3, :3] @ np.asarray(tcp, dtype=np.float64) + poses[:, :3, 3]


def axis_errors(
    gen_poses: np.ndarray, gt_poses: np.ndarray, tcp: np.ndarray, radius: float = 0.01
) -> tuple[np.ndarray, np.ndarray]:
    """(closing, approach) axis errors (G,) in radians to the near positives (module doc)."""
    gen = _as_poses(gen_poses, "gen_poses")
    gt = _as_poses(gt_poses, "gt_poses")
    closing, approach = np.full(len(gen), np.nan), np.full(len(gen), np.nan)
    if len(gen) == 0 or len(gt) == 0:
        return closing, approach
    near = cKDTree(tcp_points(gt, tcp)).query_ball_point(tcp_points(gen, tcp), r=radius)
    for i, js in enumerate(near):
        if js:
            c = np.abs(gt[js, :3, 0] @ gen[i, :3, 0]).max()
            a = (gt[js, :3, 2] @ gen[i, :3, 2]).max()
            closing[i], approach[i] = np.arccos(min(c, 1.0)), np.arccos(np.clip(a, -1.0, 1.0))
    return closing, approach


def axis_error_summary(
    closing: np.ndarray, approach: np.ndarray, masks: Mapping[str, np.ndarray] | None = None
) -> dict[str, float]:
    """Pooled summary of :func:`axis_errors` (G,) (module doc), in degrees; each mask (G,) bool
    adds the same keys under ``name/`` plus ``name/share`` (its share of the grasps)."""
    closing, approach = np.asarray(closing, float), np.asarray(approach, float)
    out: dict[str, float] = {}
    for name, m in {"": np.ones(len(closing), bool), **(masks or {})}.items():
        pre = f"{name}/" if name else ""
        c, a = closing[m], approach[m]
        near = np.isfinite(c)
        if name:
            out[pre + "share"] = float(m.mean()) if m.size else math.nan
        out[pre + "near_share"] = float(near.mean()) if c.size else math.nan
        for key, v in (("closing", c[near]), ("approach", a[near])):
            deg = np.degrees(v)
            out[f"{pre}{key}_err_median_deg"] = float(np.median(deg)) if deg.size else math.nan
            out[f"{pre}{key}_within15_share"] = float((deg < 15).mean()) if deg.size else math.nan
    return out
