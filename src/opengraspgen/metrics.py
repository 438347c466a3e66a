"""Evaluation metrics for a grasp generator on held-out objects (GraspGen-style).

Inputs, per test object (:class:`ObjectEval`): the generated grasps ``poses`` (G, 4, 4) (gripper
base frame in the object frame, metres), the simulated outcome ``success`` (G,) of each of them, and
the object's dense ground-truth positives ``gt_positives`` (P, 4, 4) (the offline labelled grasps
that held). A *ranking* is one score array (G,) per object (on-generator discriminator, offline
discriminator, constant scores for "no ranking", ...); scores are kept apart from the object so one
object can be scored by several rankings. Scores and thresholds must be finite.

Definitions (every number this module reports is one of these):

Grasp distance.
    Translation distance ``||t_i - t_j||`` (metres) and geodesic rotation angle
    ``angle(R_i^T R_j)`` in [0, pi] (radians). With ``symmetric=True`` (the default) the angle is
    ``min(angle(R_i^T R_j), angle(R_i^T R_j Rz(pi)))``: a parallel-jaw gripper is unchanged by a
    180 degree turn about its own z (approach) axis, so R and R Rz(pi) are the same grasp. With
    ``symmetric="axial"`` (a round suction cup, unchanged by any roll about z) it is the angle
    between the two approach axes, ``min over phi of angle(R_i^T R_j Rz(phi))``.

Coverage matrix.
    ``C[i, j]`` is True iff generated grasp i covers ground-truth grasp j:
    ``||t_i - t_j|| < trans_radius`` and, only when ``rot_radius`` is not None, also
    ``angle < rot_radius`` (strict inequalities). ``rot_radius=None`` is translation-only coverage.

Thresholds.
    A grasp is *kept* at threshold tau iff ``score >= tau``. Default thresholds: pool the scores of
    all objects and sort them in descending order (N values); if there are at most
    ``max_thresholds`` distinct values, the thresholds are all of them (the curve is then exact:
    precision and coverage only change at a score value). Otherwise they are the pooled sorted
    scores at ``max_thresholds`` evenly spaced ranks ``round(linspace(0, N - 1, max_thresholds))``
    (score quantiles, i.e. roughly equal steps in the number kept), de-duplicated. Either way the
    maximum score (kept: the top grasp(s)) and the minimum score (kept: everything) are included,
    every threshold is an actual score value, and thresholds are stored in descending order. Each
    point of the curve is computed exactly at its threshold; only the set of points is bounded.

Precision(tau).
    Pooled over objects: (number of kept grasps that succeed in simulation, summed over all
    objects) / (number of kept grasps, summed over all objects). NaN when nothing is kept.

Coverage(tau).
    Mean over the objects that have at least one ground-truth positive of the fraction of that
    object's ground-truth positives covered by at least one kept grasp of the same object. Objects
    with zero ground-truth positives are excluded from the mean (they still count in precision);
    an object with no generated grasps contributes coverage 0. NaN when no object has a
    ground-truth positive. At the lowest threshold everything is kept, so that coverage does not
    depend on the ranking.

AUC.
    Area under precision as a function of coverage. Points with NaN precision or coverage are
    dropped; the rest are sorted by coverage (ties: higher threshold first) and the first point is
    extended horizontally to coverage 0 (i.e. the curve starts at (0, precision of the highest
    threshold)); the area is the trapezoid rule over these points. So a ranking whose kept grasps
    all succeed up to its final coverage c_max has AUC = c_max, and constant scores (no ranking)
    give AUC = success rate x c_max. NaN when no point is left.

Top-k precision.
    Per object with at least one generated grasp: the success rate of its k highest-scored grasps
    (all of them if it has fewer than k); ties broken by a stable sort on -score, so the lower index
    wins. Then the unweighted mean over those objects (NaN if there are none).

ROC AUC.
    Per object with both successful and failed generated grasps: the probability that a random
    successful grasp scores higher than a random failed one, ties counting one half (the
    Mann-Whitney statistic); then the unweighted mean over those objects (NaN if there are none).
    It measures how well a ranking separates the outcomes *within* an object (0.5 = chance),
    independent of coverage; keys ``roc_auc/name``.

EMD.
    Per object: draw m = min(n, G, P) generated and m ground-truth grasps uniformly without
    replacement (a set of size m is taken whole), build the cost matrix ``||t_i - t_j|| + angle``
    (metres + radians, ``symmetric`` as above), solve the square assignment with
    ``scipy.optimize.linear_sum_assignment`` and take the mean matched cost; average over
    ``repeats`` independent draws (one draw when both sets are taken whole). NaN if either set is
    empty. The set summary (:func:`summarize`) is the mean over objects where it is defined.

Nearest errors.
    For each generated grasp, the ground-truth positive nearest in translation (ties: lower index),
    the translation distance to it, and the (symmetric) rotation angle to that same grasp. NaN for
    every grasp when there are no ground-truth positives. Summaries pool all generated grasps of
    the objects that have ground-truth positives.

Axis errors (where is a generated grasp's rotation wrong?).
    A grasp's TCP is ``R tcp + t`` (the gripper's ``grasp_center``). For each generated grasp, the
    ground-truth positives whose TCP lies within ``radius`` (1 cm) of its TCP are its *near*
    positives. Its closing-axis error is the smallest angle between its closing axis (the x column
    of R) and a near positive's, ``arccos |x_i . x_j|`` (a parallel jaw closes the same both
    ways); its approach-axis error is the smallest ``arccos (z_i . z_j)``. Both NaN for a grasp
    without near positives. Summaries (:func:`axis_error_summary`) pool the generated grasps of
    all objects: the share with a near positive, the median of both errors over those, the share
    of those within 15 degrees, and the same restricted to the grasps a mask selects (e.g. those
    whose generator state lies near the axis-angle cut |omega| = pi).

Bootstrap.
    Percentile bootstrap over objects: resample the objects with replacement ``n_boot`` times,
    recompute the statistic on each resample, and report the (1 - ci)/2 and (1 + ci)/2 percentiles
    of the finite resampled values. For AUC differences, the threshold grid of the full set is
    reused for every resample (a resample's curve is evaluated exactly at those thresholds).

Randomness only enters through the ``rng`` arguments (a ``numpy.random.Generator`` or an int seed,
default seed 0), so every function is deterministic given it.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np
from scipy.optimize import linear_sum_assignment
from scipy.spatial import cKDTree
from scipy.stats import rankdata

from opengraspgen.se3 import rotation_angle

# Rotational symmetry of the gripper about its approach axis (module doc, "Grasp distance"):
# False none, True a 180 degree flip (parallel jaw), "axial" any roll (round suction cup).
Symmetry = bool | Literal["axial"]

# Pairs evaluated per chunk of the (G, P) matrices: bounds the float temporaries to ~25 MB.
_CHUNK_PAIRS = 1 << 20
_RZ_PI = np.diag([-1.0, -1.0, 1.0])

Curve = dict[str, np.ndarray]


def _as_poses(x: Any, name: str) -> np.ndarray:
    a = np.asarray(x, dtype=np.float64)
    if a.size == 0:
        return np.zeros((0, 4, 4))
    if a.ndim != 3 or a.shape[1:] != (4, 4):
        raise ValueError(f"{name} must have shape (N, 4, 4), got {a.shape}")
    return a


def _as_rng(rng: np.random.Generator | int | None) -> np.random.Generator:
    if isinstance(rng, np.random.Generator):
        return rng
    return np.random.default_rng(0 if rng is None else rng)


@dataclass(frozen=True)
class ObjectEval:
    """One held-out object: generated grasps with their simulated outcome, and the ground truth."""

    object_id: str
    poses: np.ndarray  # (G, 4, 4) generated grasps
    success: np.ndarray  # (G,) bool, simulated outcome of each generated grasp
    gt_positives: np.ndarray  # (P, 4, 4) ground-truth positive grasps

    def __post_init__(self) -> None:
        poses = _as_poses(self.poses, "poses")
        success = np.asarray(self.success, dtype=bool).reshape(-1)
        if success.shape != (len(poses),):
            raise ValueError(f"success has {success.size} entries for {len(poses)} poses")
        object.__setattr__(self, "poses", poses)
        object.__setattr__(self, "success", success)
        object.__setattr__(self, "gt_positives", _as_poses(self.gt_positives, "gt_positives"))

    @property
    def n_grasps(self) -> int:
        return len(self.poses)

    @property
    def n_gt(self) -> int:
        return len(self.gt_positives)


# ---------------------------------------------------------------------------------------------
# Pairwise grasp distances
# ---------------------------------------------------------------------------------------------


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


# ---------------------------------------------------------------------------------------------
# Precision-coverage curve
# ---------------------------------------------------------------------------------------------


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


# ---------------------------------------------------------------------------------------------
# Top-k precision, EMD, nearest errors
# ---------------------------------------------------------------------------------------------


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


# ---------------------------------------------------------------------------------------------
# Bootstrap over objects
# ---------------------------------------------------------------------------------------------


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


# ---------------------------------------------------------------------------------------------
# Reports
# ---------------------------------------------------------------------------------------------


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
