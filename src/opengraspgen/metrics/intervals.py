"""Bootstrap intervals over objects, and paired differences over units."""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from opengraspgen.metrics.base import ObjectEval, Symmetry, _as_rng
from opengraspgen.metrics.coverage import object_coverage_matrices
from opengraspgen.metrics.curves import _auc_arrays, auc, curve_table


def resample_weights(n_obj: int, n_boot: int, rng: np.random.Generator) -> np.ndarray:
    """(n_boot, n_obj) multiplicities of objects drawn with replacement."""
    idx = rng.integers(0, n_obj, size=(n_boot, n_obj))
    flat = (idx + n_obj * np.arange(n_boot)[:, None]).ravel()
    return np.bincount(flat, minlength=n_boot * n_obj).reshape(n_boot, n_obj).astype(np.float64)


def _percentiles(values: np.ndarray, ci: float) -> tuple[float, float]:
    v = values[np.isfinite(values)]
    if v.size == 0:
        return math.nan, math.nan
    lo, hi = np.percentile(v, [50.0 * (1.0 - ci), 50.0 * (1.0 + ci)])
    return float(lo), float(hi)


def bootstrap_auc_interval(
    objects: Sequence[ObjectEval],
    scores: Sequence[np.ndarray],
    n_boot: int,
    seed: int,
    trans_radius: float,
) -> dict[str, float]:
    """95 % percentile interval {"low", "high"} of the precision-coverage AUC, resampling the
    objects with replacement: one curve table, `n_boot` weight vectors (`resample_weights`)."""
    cms = object_coverage_matrices(objects, trans_radius)
    tab = curve_table(objects, scores, coverage_matrices=cms)
    W = resample_weights(len(objects), n_boot, np.random.default_rng(seed))
    p, c, _ = tab.weighted(W)
    vals = np.array(
        [
            auc({"precision": p[i], "coverage": c[i], "thresholds": tab.thresholds})
            for i in range(n_boot)
        ]
    )
    vals = vals[np.isfinite(vals)]
    if not vals.size:
        return {"low": math.nan, "high": math.nan}
    return {"low": float(np.percentile(vals, 2.5)), "high": float(np.percentile(vals, 97.5))}


def bootstrap_auc_difference(
    objects: Sequence[ObjectEval],
    scores_a: Sequence[np.ndarray],
    scores_b: Sequence[np.ndarray],
    n_boot: int = 1000,
    rng: np.random.Generator | int | None = 0,
    *,
    ci: float = 0.95,
    trans_radius: float = 0.01,
    rot_radius: float | None = None,
    symmetric: Symmetry = True,
    max_thresholds: int = 200,
    coverage_matrices: Sequence[np.ndarray] | None = None,
) -> dict[str, float]:
    """Bootstrap AUC(a) - AUC(b) over objects.

    Returns {"estimate": difference on the full set, "mean": mean over resamples, "low", "high":
    percentile interval, "p_a_gt_b": fraction of resamples with AUC(a) > AUC(b) strictly}, all
    over the resamples whose difference is finite. Both rankings share the coverage matrices and
    the same object resamples; each keeps its own full-set threshold grid.
    """
    rng = _as_rng(rng)
    if coverage_matrices is None:
        coverage_matrices = object_coverage_matrices(objects, trans_radius, rot_radius, symmetric)
    kw = {"coverage_matrices": coverage_matrices, "max_thresholds": max_thresholds}
    tabs = [curve_table(objects, s, **kw) for s in (scores_a, scores_b)]
    estimate = auc(tabs[0].curve()) - auc(tabs[1].curve())
    W = resample_weights(len(objects), int(n_boot), rng)
    aucs = []
    for tab in tabs:
        p, c, _ = tab.weighted(W)
        aucs.append(np.array([_auc_arrays(c[i], p[i], tab.thresholds) for i in range(len(W))]))
    diff = aucs[0] - aucs[1]
    diff = diff[np.isfinite(diff)]
    if diff.size == 0:
        return {
            "estimate": float(estimate),
            "mean": math.nan,
            "low": math.nan,
            "high": math.nan,
            "p_a_gt_b": math.nan,
        }
    low, high = _percentiles(diff, ci)
    return {
        "estimate": float(estimate),
        "mean": float(diff.mean()),
        "low": low,
        "high": high,
        "p_a_gt_b": float(np.mean(diff > 0)),
    }


def paired_rate_difference(
    success_a: Sequence[np.ndarray], success_b: Sequence[np.ndarray], n_boot: int, seed: int
) -> dict[str, float]:
    """Success rate of variant a minus variant b, over units matched by position (one boolean
    array per unit, the same length in a and b): the pooled estimate and a 95 % bootstrap
    interval over units (each resample draws units, with their grasps)."""
    sa = np.array([s.sum() for s in success_a], float)
    sb = np.array([s.sum() for s in success_b], float)
    g = np.array([len(s) for s in success_a], float)
    rng = np.random.default_rng(seed)
    idx = rng.integers(0, len(g), (n_boot, len(g)))
    d = (sa[idx].sum(1) - sb[idx].sum(1)) / g[idx].sum(1)
    return {
        "estimate": round(float((sa.sum() - sb.sum()) / g.sum()), 4),
        "low": round(float(np.quantile(d, 0.025)), 4),
        "high": round(float(np.quantile(d, 0.975)), 4),
    }
