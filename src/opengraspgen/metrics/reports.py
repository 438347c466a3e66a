"""Curves and metrics of several rankings, as the evaluation reports them."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from opengraspgen.metrics.base import Curve, ObjectEval, Symmetry, _as_rng
from opengraspgen.metrics.coverage import object_coverage_matrices
from opengraspgen.metrics.curves import auc, precision_coverage_curve
from opengraspgen.metrics.errors import emd, mean_roc_auc, nearest_errors, top_k_precision


def ranking_curves(
    objects: Sequence[ObjectEval],
    rankings: Mapping[str, Sequence[np.ndarray]],
    *,
    trans_radius: float = 0.01,
    rot_radius: float | None = None,
    symmetric: Symmetry = True,
    max_thresholds: int = 200,
    coverage_matrices: Sequence[np.ndarray] | None = None,
) -> dict[str, Curve]:
    """:func:`precision_coverage_curve` of every ranking, sharing the coverage matrices."""
    if coverage_matrices is None:
        coverage_matrices = object_coverage_matrices(objects, trans_radius, rot_radius, symmetric)
    return {
        name: precision_coverage_curve(
            objects, s, coverage_matrices=coverage_matrices, max_thresholds=max_thresholds
        )
        for name, s in rankings.items()
    }


def curve_points(curves: Mapping[str, Mapping[str, np.ndarray]]) -> list[dict[str, Any]]:
    """Flat JSON list for a DVC plot: [{"ranking", "coverage", "precision", "threshold"}, ...],
    in descending threshold order per ranking; points with NaN precision or coverage are left out
    (JSON has no NaN)."""
    points = []
    for name, cv in curves.items():
        for t, c, p in zip(cv["thresholds"], cv["coverage"], cv["precision"]):
            if math.isfinite(c) and math.isfinite(p):
                points.append(
                    {
                        "ranking": str(name),
                        "coverage": float(c),
                        "precision": float(p),
                        "threshold": float(t),
                    }
                )
    return points


def summarize(
    objects: Sequence[ObjectEval],
    rankings: Mapping[str, Sequence[np.ndarray]],
    *,
    trans_radius: float = 0.01,
    rot_radius: float = 0.5,
    symmetric: Symmetry = True,
    max_thresholds: int = 200,
    top_ks: Sequence[int] = (1, 10, 100),
    emd_n: int = 500,
    emd_repeats: int = 5,
    rng: np.random.Generator | int | None = 0,
) -> dict[str, float]:
    """Flat dict of plain floats (JSON-ready).

    Per ranking ``name``: ``auc/name``, ``coverage/name`` (translation-only coverage, at the lowest
    threshold: everything kept), ``auc_rot/name`` and ``coverage_rot/name`` (coverage also requires
    angle < ``rot_radius``), ``precision_top{k}/name`` for k in ``top_ks``, ``roc_auc/name``. Ranking-independent:
    ``emd`` (mean over objects with grasps and gt), ``trans_err_mean`` and ``rot_err_mean`` (pooled
    over the generated grasps of objects with gt), ``success_rate`` (pooled over all generated
    grasps), ``n_objects``, ``n_grasps``. A value is NaN only where its definition (module doc) says
    so: no object with gt positives (auc, coverage, errors), no generated grasps at all (auc,
    precision, success_rate), no object with both (emd).
    """
    rng = _as_rng(rng)
    out: dict[str, float] = {}
    cms = {
        "": object_coverage_matrices(objects, trans_radius, None, symmetric),
        "_rot": object_coverage_matrices(objects, trans_radius, rot_radius, symmetric),
    }
    for name, scores in rankings.items():
        for suffix, cm in cms.items():
            cv = precision_coverage_curve(
                objects, scores, coverage_matrices=cm, max_thresholds=max_thresholds
            )
            out[f"auc{suffix}/{name}"] = auc(cv)
            out[f"coverage{suffix}/{name}"] = (
                float(cv["coverage"][-1])
                if cv["coverage"].size
                else (0.0 if any(o.n_gt for o in objects) else math.nan)
            )
        for k in top_ks:
            out[f"precision_top{k}/{name}"] = top_k_precision(objects, scores, k)
        out[f"roc_auc/{name}"] = mean_roc_auc(objects, scores)
    emds = [emd(o.poses, o.gt_positives, emd_n, emd_repeats, rng, symmetric) for o in objects]
    emds = [e for e in emds if math.isfinite(e)]
    out["emd"] = float(np.mean(emds)) if emds else math.nan
    errs = [nearest_errors(o.poses, o.gt_positives, symmetric) for o in objects if o.n_gt]
    t_all = np.concatenate([e[0] for e in errs] + [np.zeros(0)])
    r_all = np.concatenate([e[1] for e in errs] + [np.zeros(0)])
    out["trans_err_mean"] = float(t_all.mean()) if t_all.size else math.nan
    out["rot_err_mean"] = float(r_all.mean()) if r_all.size else math.nan
    succ = np.concatenate([o.success for o in objects] + [np.zeros(0, dtype=bool)])
    out["success_rate"] = float(succ.mean()) if succ.size else math.nan
    out["n_objects"] = float(len(objects))
    out["n_grasps"] = float(succ.size)
    return {k: float(v) for k, v in out.items()}
