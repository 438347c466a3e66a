"""The precision-coverage curve and its AUC (definitions in `opengraspgen.metrics`)."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from opengraspgen.metrics.base import Curve, ObjectEval, Symmetry
from opengraspgen.metrics.coverage import object_coverage_matrices


def _check_scores(objects: Sequence[ObjectEval], scores: Sequence[np.ndarray]) -> list[np.ndarray]:
    if len(scores) != len(objects):
        raise ValueError(f"{len(scores)} score arrays for {len(objects)} objects")
    out = []
    for o, s in zip(objects, scores):
        s = np.asarray(s, dtype=np.float64).reshape(-1)
        if s.shape != (o.n_grasps,):
            raise ValueError(f"{o.object_id}: {s.size} scores for {o.n_grasps} grasps")
        if not np.all(np.isfinite(s)):
            raise ValueError(f"{o.object_id}: scores must be finite")
        out.append(s)
    return out


def default_thresholds(scores: Sequence[np.ndarray], max_thresholds: int = 200) -> np.ndarray:
    """Descending thresholds: all distinct pooled scores, or pooled-score quantiles (module doc)."""
    pooled = np.concatenate([np.asarray(s, dtype=np.float64).reshape(-1) for s in scores] + [[]])
    if pooled.size == 0:
        return np.zeros(0)
    desc = np.sort(pooled)[::-1]
    uniq = np.unique(desc)[::-1]
    if len(uniq) <= max_thresholds:
        return uniq
    idx = np.round(np.linspace(0, len(desc) - 1, max(2, max_thresholds))).astype(int)
    return np.unique(desc[idx])[::-1]


def _best_cover_score(C: np.ndarray, s: np.ndarray) -> np.ndarray:
    """(P,) highest score among the grasps covering each gt (-inf if none covers it)."""
    G, P = C.shape
    if G == 0 or P == 0:
        return np.full(P, -np.inf)
    order = np.argsort(-s, kind="stable")
    Cs = C[order]
    first = Cs.argmax(axis=0)  # first covering grasp in descending score order
    return np.where(Cs.any(axis=0), s[order][first], -np.inf)


@dataclass(frozen=True)
class CurveTable:
    """Per-object counts at each threshold, so a (weighted) curve is just weighted sums.

    ``kept[o, t]`` and ``succeeded[o, t]`` count object o's grasps with score >= thresholds[t]
    (all / successful ones); ``covered[o, t]`` is the fraction of its gt positives covered by
    them (0 where it has none); ``has_gt[o]`` says whether it counts in the coverage mean.
    """

    thresholds: np.ndarray  # (T,) descending
    kept: np.ndarray  # (O, T)
    succeeded: np.ndarray  # (O, T)
    covered: np.ndarray  # (O, T)
    has_gt: np.ndarray  # (O,) bool

    def weighted(self, weights: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Object weights (B, O) (e.g. bootstrap multiplicities) -> precision, coverage, n_kept
        each (B, T). Weights of all ones give the plain curve."""
        W = np.atleast_2d(np.asarray(weights, dtype=np.float64))
        n_kept = W @ self.kept
        n_succ = W @ self.succeeded
        precision = np.full_like(n_kept, np.nan)
        np.divide(n_succ, n_kept, out=precision, where=n_kept > 0)
        w_gt = W @ self.has_gt.astype(np.float64)  # (B,)
        cov_sum = W @ self.covered
        coverage = np.full_like(cov_sum, np.nan)
        np.divide(cov_sum, w_gt[:, None], out=coverage, where=(w_gt > 0)[:, None])
        return precision, coverage, n_kept

    def curve(self) -> Curve:
        p, c, n = self.weighted(np.ones(len(self.has_gt)))
        return {
            "thresholds": self.thresholds.copy(),
            "precision": p[0],
            "coverage": c[0],
            "n_kept": n[0],
        }


def curve_table(
    objects: Sequence[ObjectEval],
    scores: Sequence[np.ndarray],
    thresholds: np.ndarray | None = None,
    *,
    coverage_matrices: Sequence[np.ndarray] | None = None,
    trans_radius: float = 0.01,
    rot_radius: float | None = None,
    symmetric: Symmetry = True,
    max_thresholds: int = 200,
) -> CurveTable:
    """Build the :class:`CurveTable` of one ranking (coverage matrices computed if not given)."""
    scores = _check_scores(objects, scores)
    if thresholds is None:
        thr = default_thresholds(scores, max_thresholds)
    else:
        thr = np.unique(np.asarray(thresholds, dtype=np.float64).reshape(-1))[::-1]
        if not np.all(np.isfinite(thr)):
            raise ValueError("thresholds must be finite")
    if coverage_matrices is None:
        coverage_matrices = object_coverage_matrices(objects, trans_radius, rot_radius, symmetric)
    O, T = len(objects), len(thr)
    kept = np.zeros((O, T))
    succ = np.zeros((O, T))
    cov = np.zeros((O, T))
    has_gt = np.array([o.n_gt > 0 for o in objects], dtype=bool)
    for k, (o, s, C) in enumerate(zip(objects, scores, coverage_matrices)):
        if C.shape != (o.n_grasps, o.n_gt):
            raise ValueError(f"{o.object_id}: coverage matrix {C.shape}")
        order = np.argsort(-s, kind="stable")
        n = o.n_grasps - np.searchsorted(np.sort(s), thr, side="left")  # count of s >= tau
        cum = np.concatenate([[0], np.cumsum(o.success[order])])
        kept[k], succ[k] = n, cum[n]
        if o.n_gt:
            best = np.sort(_best_cover_score(C, s))
            cov[k] = (o.n_gt - np.searchsorted(best, thr, side="left")) / o.n_gt
    return CurveTable(thr, kept, succ, cov, has_gt)


def precision_coverage_curve(
    objects: Sequence[ObjectEval],
    scores: Sequence[np.ndarray],
    thresholds: np.ndarray | None = None,
    trans_radius: float = 0.01,
    rot_radius: float | None = None,
    *,
    symmetric: Symmetry = True,
    max_thresholds: int = 200,
    coverage_matrices: Sequence[np.ndarray] | None = None,
) -> Curve:
    """{"thresholds", "precision", "coverage", "n_kept"} arrays (T,), thresholds descending."""
    return curve_table(
        objects,
        scores,
        thresholds,
        coverage_matrices=coverage_matrices,
        trans_radius=trans_radius,
        rot_radius=rot_radius,
        symmetric=symmetric,
        max_thresholds=max_thresholds,
    ).curve()


def _auc_arrays(coverage: np.ndarray, precision: np.ndarray, thresholds: np.ndarray) -> float:
    ok = np.isfinite(coverage) & np.isfinite(precision)
    if not ok.any():
        return math.nan
    c, p, t = coverage[ok], precision[ok], thresholds[ok]
    order = np.lexsort((-t, c))  # by coverage, ties: higher threshold first
    x = np.concatenate([[0.0], c[order]])
    y = np.concatenate([[p[order[0]]], p[order]])
    return float(np.sum(np.diff(x) * (y[1:] + y[:-1]) * 0.5))


def auc(curve: Mapping[str, np.ndarray]) -> float:
    """Area under precision(coverage), first point extended to coverage 0 (module doc)."""
    c = np.asarray(curve["coverage"], dtype=np.float64)
    p = np.asarray(curve["precision"], dtype=np.float64)
    t = np.asarray(curve.get("thresholds", -np.arange(len(c))), dtype=np.float64)
    return _auc_arrays(c, p, t)
