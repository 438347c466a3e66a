"""What a perfect generator would score against the labels: their floors and ceilings.

The generator is scored against the offline positives of each object, a finite sample of the
grasps that hold: ~1000 antipodal candidates, i.e. a few hundred contact pairs with `n_rolls`
rolls about each pair's closing axis (the rolls of a pair share its TCP and closing axis). A
generator that samples the true distribution of good grasps perfectly still produces grasps that
are not in that sample. `floors` plays such a generator with the labels themselves:

- **Closing-axis floor** (issue 13's 10° bar): for every positive, `metrics.axis_errors` to the
  positives of the *other* contact pairs. A new grasp drawn from the same distribution meets the
  labels the way a held-out contact pair does. Leaving out only the grasp itself would find its
  own pair's other rolls, with the same axis, and read 0°.
- **Coverage ceiling** (the 0.2 bar) and translation / rotation error floors: split each object's
  contact pairs at random into halves A and B, draw `grasps` positives of A (what evaluate and
  validation generate per cloud: 200), and score them against B exactly as generated grasps are
  scored against the positives (`coverage_matrix`, 1 cm; `nearest_errors`; `axis_errors`). B has
  half the pairs, so its closing-axis error is above the full-density floor; coverage, a share
  of B, does not depend on B's size.

`evaluate` reports them beside the generator's numbers (`floors/...`, `fit/floors/...`);
`python -m experiments.metric_floors` per split of all objects.
"""

from __future__ import annotations

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

from opengraspgen import metrics
from opengraspgen.io import derive_seed

SAME_TCP = 1e-3  # m: the rolls of one contact pair share the TCP (to float precision)
SAME_AXIS = np.radians(0.5)  # ... and the closing axis (up to sign)


def contact_pairs(poses: np.ndarray, tcp: np.ndarray) -> np.ndarray:
    """(G,) contact-pair label of every grasp: grasps with the same TCP (within 1 mm) and closing
    axis (within 0.5°, either sign) are rolls of one pair (connected components)."""
    n = len(poses)
    pairs = np.array(
        sorted(cKDTree(metrics.tcp_points(poses, tcp)).query_pairs(SAME_TCP)), dtype=int
    )
    if len(pairs):
        dots = np.einsum("ij,ij->i", poses[pairs[:, 0], :3, 0], poses[pairs[:, 1], :3, 0])
        pairs = pairs[np.abs(dots) > np.cos(SAME_AXIS)]
    graph = coo_matrix(
        (np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1]) if len(pairs) else ([], [])), (n, n)
    )
    return connected_components(graph, directed=False)[1]


def leave_pair_out_closing(
    poses: np.ndarray, labels: np.ndarray, tcp: np.ndarray, radius: float = 0.01
) -> np.ndarray:
    """(G,) closing-axis error (rad, NaN = no other pair's TCP within `radius`) of every positive to
    the positives of the other contact pairs."""
    out = np.full(len(poses), np.nan)
    for pair in np.unique(labels):
        own = labels == pair
        if (~own).any():
            out[own] = metrics.axis_errors(poses[own], poses[~own], tcp, radius)[0]
    return out


def oracle_draw(
    poses: np.ndarray,
    labels: np.ndarray,
    n: int,
    rng: np.random.Generator,
    tcp: np.ndarray,
    symmetry: metrics.Symmetry,
    radius: float = 0.01,
) -> dict | None:
    """n positives of a random half of the contact pairs, scored against the other half
    (coverage and axis errors within `radius`)."""
    in_a = rng.random(labels.max() + 1) < 0.5
    a, b = np.flatnonzero(in_a[labels]), np.flatnonzero(~in_a[labels])
    if len(a) == 0 or len(b) == 0:
        return None
    gen, gt = poses[rng.choice(a, n, replace=len(a) < n)], poses[b]
    te, re = metrics.nearest_errors(gen, gt, symmetry)
    closing = metrics.axis_errors(gen, gt, tcp, radius)[0]
    return {
        "coverage": float(metrics.coverage_matrix(gen, gt, radius).any(0).mean()),
        "trans_err_m": float(np.mean(te)),
        "rot_err_rad": float(np.mean(re)),
        "closing": closing[np.isfinite(closing)],
    }


def summarise(closing_deg: np.ndarray) -> dict:
    """Median and shares within 10° / 15° of closing-axis errors (degrees); None if there are none
    (no grasp had a positive of another pair within the radius)."""
    if len(closing_deg) == 0:
        return dict.fromkeys(
            ("closing_err_median_deg", "closing_within10_share", "closing_within15_share")
        )
    return {
        "closing_err_median_deg": round(float(np.median(closing_deg)), 2),
        "closing_within10_share": round(float(np.mean(closing_deg < 10)), 3),
        "closing_within15_share": round(float(np.mean(closing_deg < 15)), 3),
    }


def floors(
    objs,
    tcp: np.ndarray,
    symmetry: metrics.Symmetry,
    grasps: int,
    seed: int,
    radius: float = 0.01,
) -> dict:
    """The floors of a set of objects (`ObjectGrasps`; module doc); {"objects": 0} if none has
    two positives."""
    n_pairs, loo, draws = [], [], []
    for o in objs:
        poses = o.positives()
        if len(poses) < 2:
            continue
        labels = contact_pairs(poses, tcp)
        n_pairs.append(int(labels.max() + 1))
        c = leave_pair_out_closing(poses, labels, tcp, radius)
        loo.append(np.degrees(c[np.isfinite(c)]))
        d = oracle_draw(
            poses,
            labels,
            grasps,
            np.random.default_rng(derive_seed(seed, "floor", o.id)),
            tcp,
            symmetry,
            radius,
        )
        if d:
            draws.append(d)
    if not draws:
        return {"objects": 0}
    return {
        "objects": len(n_pairs),
        "contact_pairs_per_object_median": float(np.median(n_pairs)),
        "leave_pair_out": summarise(np.concatenate(loo)),
        "oracle_sampler": {
            "grasps": grasps,
            "coverage": round(float(np.mean([d["coverage"] for d in draws])), 4),
            "trans_err_cm": round(100 * float(np.mean([d["trans_err_m"] for d in draws])), 3),
            "rot_err_rad": round(float(np.mean([d["rot_err_rad"] for d in draws])), 4),
            **summarise(np.degrees(np.concatenate([d["closing"] for d in draws]))),
        },
    }
