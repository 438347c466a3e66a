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

from opengraspgen.metrics.base import Curve, ObjectEval, Symmetry
from opengraspgen.metrics.coverage import coverage_matrix, object_coverage_matrices
from opengraspgen.metrics.curves import (
    CurveTable,
    auc,
    curve_table,
    default_thresholds,
    precision_coverage_curve,
)
from opengraspgen.metrics.errors import (
    axis_error_summary,
    axis_errors,
    emd,
    mean_roc_auc,
    nearest_error_summary,
    nearest_errors,
    roc_auc,
    tcp_points,
    top_k_precision,
)
from opengraspgen.metrics.intervals import (
    bootstrap_auc_difference,
    bootstrap_auc_interval,
    paired_rate_difference,
    resample_weights,
)
from opengraspgen.metrics.reports import curve_points, ranking_curves, summarize

__all__ = [
    "Curve",
    "CurveTable",
    "ObjectEval",
    "Symmetry",
    "auc",
    "axis_error_summary",
    "axis_errors",
    "bootstrap_auc_difference",
    "bootstrap_auc_interval",
    "coverage_matrix",
    "curve_points",
    "curve_table",
    "default_thresholds",
    "emd",
    "mean_roc_auc",
    "nearest_error_summary",
    "nearest_errors",
    "object_coverage_matrices",
    "paired_rate_difference",
    "precision_coverage_curve",
    "ranking_curves",
    "resample_weights",
    "roc_auc",
    "summarize",
    "tcp_points",
    "top_k_precision",
]
