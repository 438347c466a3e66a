import json
import math

import numpy as np
import pytest

from opengraspgen import metrics as M
from opengraspgen import se3
from opengraspgen.metrics import coverage as coverage_module

RZ_PI = np.diag([-1.0, -1.0, 1.0])


def pose(t=(0.0, 0.0, 0.0), rotvec=(0.0, 0.0, 0.0)):
    return se3.make_pose(se3.so3_exp(np.asarray(rotvec, dtype=float)), np.asarray(t, dtype=float))


def poses_at(points):
    """Identity-rotation grasps at the given positions, (N, 4, 4)."""
    return se3.make_pose(np.eye(3), np.asarray(points, dtype=float))


def random_poses(n, rng, scale=0.1):
    return se3.make_pose(se3.random_rotations(n, rng), rng.uniform(-scale, scale, size=(n, 3)))


def spread(n, spacing=0.05):
    """n grasps far apart (no cross-coverage at 1 cm)."""
    return poses_at(np.stack([np.arange(n) * spacing, np.zeros(n), np.zeros(n)], 1))


@pytest.fixture
def hand_object():
    """4 generated grasps, each covering exactly its own one of 4 gt positives."""
    gt = spread(4)
    gen = gt.copy()
    gen[:, :3, 3] += [0.002, 0.0, 0.0]
    obj = M.ObjectEval("hand", gen, np.array([1, 1, 0, 0], bool), gt)
    return obj, np.array([0.9, 0.8, 0.7, 0.1])


# --- coverage matrix -------------------------------------------------------------------------


def test_coverage_translation_radius():
    gt = poses_at([[0, 0, 0]])
    gen = poses_at([[0.005, 0, 0], [0.015, 0, 0]])
    C = M.coverage_matrix(gen, gt, trans_radius=0.01)
    assert C.shape == (2, 1) and C.dtype == bool
    assert C[:, 0].tolist() == [True, False]


def test_coverage_rotation_aware_and_symmetry():
    gt = np.stack([pose()])
    one_rad = np.stack([pose(rotvec=(1.0, 0, 0))])
    assert M.coverage_matrix(one_rad, gt, rot_radius=None)[0, 0]  # translation only: covered
    assert not M.coverage_matrix(one_rad, gt, rot_radius=0.5)[0, 0]
    assert M.coverage_matrix(np.stack([pose(rotvec=(0.3, 0, 0))]), gt, rot_radius=0.5)[0, 0]
    # 180 degrees about the gripper's own z axis, on a rotated base grasp
    base = pose(t=(0.01, 0.02, 0.0), rotvec=(0.4, -0.7, 0.2))
    flipped = base.copy()
    flipped[:3, :3] = base[:3, :3] @ RZ_PI
    assert M.coverage_matrix(flipped[None], base[None], rot_radius=0.5, symmetric=True)[0, 0]
    assert not M.coverage_matrix(flipped[None], base[None], rot_radius=0.5, symmetric=False)[0, 0]
    # a 180 degree flip about x is not a symmetry
    xflip = base.copy()
    xflip[:3, :3] = base[:3, :3] @ np.diag([1.0, -1.0, -1.0])
    assert not M.coverage_matrix(xflip[None], base[None], rot_radius=0.5, symmetric=True)[0, 0]


def test_coverage_matrix_matches_brute_force_across_chunks(monkeypatch):
    rng = np.random.default_rng(3)
    gen, gt = random_poses(57, rng, 0.02), random_poses(41, rng, 0.02)
    monkeypatch.setattr(coverage_module, "_CHUNK_PAIRS", 100)  # force many chunks
    C = M.coverage_matrix(gen, gt, trans_radius=0.01, rot_radius=1.0, symmetric=True)
    rel = np.swapaxes(gen[:, None, :3, :3], -1, -2) @ gt[None, :, :3, :3]
    ang = np.minimum(se3.rotation_angle(rel), se3.rotation_angle(rel @ RZ_PI))
    dist = np.linalg.norm(gen[:, None, :3, 3] - gt[None, :, :3, 3], axis=-1)
    expected = (dist < 0.01) & (ang < 1.0)
    assert 0 < expected.sum() < expected.size
    np.testing.assert_array_equal(C, expected)


# --- precision / coverage / AUC ----------------------------------------------------------------


def test_curve_hand_case(hand_object):
    obj, s = hand_object
    cv = M.precision_coverage_curve([obj], [s])
    np.testing.assert_allclose(cv["thresholds"], [0.9, 0.8, 0.7, 0.1])
    np.testing.assert_allclose(cv["precision"], [1.0, 1.0, 2 / 3, 0.5])
    np.testing.assert_allclose(cv["coverage"], [0.25, 0.5, 0.75, 1.0])
    np.testing.assert_array_equal(cv["n_kept"], [1, 2, 3, 4])
    at = M.precision_coverage_curve([obj], [s], thresholds=[0.8])
    assert at["precision"][0] == 1.0 and at["coverage"][0] == 0.5
    # by hand: 0.25*1 (extension to 0) + 0.25*1 + 0.25*(1+2/3)/2 + 0.25*(2/3+1/2)/2
    expected = 0.25 + 0.25 + 0.25 * (5 / 3) / 2 + 0.25 * (7 / 6) / 2
    assert M.auc(cv) == pytest.approx(expected, abs=1e-12)


def test_auc_perfect_vs_reversed(hand_object):
    obj, _ = hand_object
    perfect = M.auc(M.precision_coverage_curve([obj], [np.array([4.0, 3.0, 2.0, 1.0])]))
    reversed_ = M.auc(M.precision_coverage_curve([obj], [np.array([1.0, 2.0, 3.0, 4.0])]))
    assert perfect > reversed_
    # reversed by hand: (0.25, 0), (0.5, 0), (0.75, 1/3), (1, 1/2)
    assert reversed_ == pytest.approx(0.25 * (1 / 3) / 2 + 0.25 * (1 / 3 + 1 / 2) / 2)
    # a ranking that only keeps successes (everything it covers succeeds) has AUC = c_max
    only_good = M.ObjectEval("g", obj.poses[:2], np.array([True, True]), obj.gt_positives)
    cv = M.precision_coverage_curve([only_good], [np.array([0.5, 0.2])])
    assert M.auc(cv) == pytest.approx(0.5)


def test_auc_constant_and_random_ranking():
    rng = np.random.default_rng(0)
    n = 4000
    gt = poses_at(rng.uniform(-1, 1, size=(n, 3)))
    obj = M.ObjectEval("r", gt.copy(), rng.random(n) < 0.3, gt)
    rate = obj.success.mean()
    const = M.precision_coverage_curve([obj], [np.zeros(n)])
    assert len(const["thresholds"]) == 1
    cov_all = const["coverage"][-1]
    assert cov_all == 1.0
    assert M.auc(const) == pytest.approx(rate * cov_all, abs=1e-12)
    rand = M.auc(M.precision_coverage_curve([obj], [rng.random(n)]))
    assert rand == pytest.approx(rate * cov_all, abs=0.03)
    assert M.auc(M.precision_coverage_curve([obj], [obj.success + rng.random(n) * 0.1])) > 0.45


def test_auc_ignores_nan_and_extends_first_point():
    cv = {
        "thresholds": np.array([3.0, 2.0, 1.0]),
        "precision": np.array([np.nan, 0.8, 0.4]),
        "coverage": np.array([np.nan, 0.5, 1.0]),
    }
    assert M.auc(cv) == pytest.approx(0.5 * 0.8 + 0.5 * 0.6)
    assert math.isnan(
        M.auc({"thresholds": np.zeros(1), "precision": np.full(1, np.nan), "coverage": np.zeros(1)})
    )


def test_pooled_precision_two_objects():
    # object A: 3 grasps (scores .9 .6 .2; success 1 0 1), 2 gt, grasp 0 covers gt 0, grasp 2 gt 1
    gt_a = spread(2)
    gen_a = poses_at([[0.0, 0, 0], [0.5, 0, 0], [0.05, 0, 0]])
    a = M.ObjectEval("a", gen_a, np.array([1, 0, 1], bool), gt_a)
    # object B: 5 grasps (scores .8 .7 .5 .4 .3; success 0 0 1 1 1), 1 gt covered by grasp 4 only
    gen_b = poses_at([[1, 0, 0], [2, 0, 0], [3, 0, 0], [4, 0, 0], [0, 0, 0]])
    b = M.ObjectEval("b", gen_b, np.array([0, 0, 1, 1, 1], bool), poses_at([[0, 0, 0]]))
    # object C: no gt -> counts for precision only
    c = M.ObjectEval("c", poses_at([[0, 0, 0]]), np.array([True]), np.zeros((0, 4, 4)))
    scores = [np.array([0.9, 0.6, 0.2]), np.array([0.8, 0.7, 0.5, 0.4, 0.3]), np.array([0.65])]
    cv = M.precision_coverage_curve([a, b, c], scores, thresholds=[0.65, 0.5, 0.2])
    np.testing.assert_allclose(cv["thresholds"], [0.65, 0.5, 0.2])
    # tau=.65: kept A{.9} B{.8,.7} C{.65} -> 2/4 succeed; coverage mean(1/2, 0) (C excluded)
    # tau=.5 : kept A{.9,.6} B{.8,.7,.5} C -> 3/6;        coverage mean(1/2, 0)
    # tau=.2 : everything (9 grasps, 6 succeed);           coverage mean(1, 1)
    np.testing.assert_allclose(cv["precision"], [2 / 4, 3 / 6, 6 / 9])
    np.testing.assert_allclose(cv["coverage"], [0.25, 0.25, 1.0])
    np.testing.assert_array_equal(cv["n_kept"], [4, 6, 9])
    # nothing kept -> NaN precision (documented)
    high = M.precision_coverage_curve([a, b, c], scores, thresholds=[5.0])
    assert math.isnan(high["precision"][0]) and high["coverage"][0] == 0.0


def test_default_thresholds_bounded_and_include_extremes():
    rng = np.random.default_rng(1)
    s = [rng.random(700), rng.random(500)]
    thr = M.default_thresholds(s, max_thresholds=50)
    pooled = np.concatenate(s)
    assert 2 <= len(thr) <= 50
    assert thr[0] == pooled.max() and thr[-1] == pooled.min()
    assert np.all(np.diff(thr) < 0) and np.all(np.isin(thr, pooled))
    small = M.default_thresholds([np.array([0.3, 0.1, 0.3, 0.2])])
    np.testing.assert_array_equal(small, [0.3, 0.2, 0.1])


# --- top-k ------------------------------------------------------------------------------------


def test_top_k_precision_ties_and_short_objects():
    z = np.zeros((0, 4, 4))
    a = M.ObjectEval("a", spread(4), np.array([0, 1, 1, 0], bool), z)
    b = M.ObjectEval("b", spread(2), np.array([1, 0], bool), z)
    e = M.ObjectEval("e", z, np.zeros(0, bool), z)  # no grasps: excluded
    sa = np.array([0.5, 0.5, 0.9, 0.5])  # order: 2, then ties 0, 1, 3 by index
    sb = np.array([0.1, 0.2])  # order: 1, 0
    scores = [sa, sb, np.zeros(0)]
    assert M.top_k_precision([a, b, e], scores, 1) == pytest.approx((1.0 + 0.0) / 2)
    assert M.top_k_precision([a, b, e], scores, 2) == pytest.approx((0.5 + 0.5) / 2)
    assert M.top_k_precision([a, b, e], scores, 3) == pytest.approx((2 / 3 + 0.5) / 2)
    assert M.top_k_precision([a, b, e], scores, 100) == pytest.approx((0.5 + 0.5) / 2)
    assert math.isnan(M.top_k_precision([e], [np.zeros(0)], 1))


# --- EMD / nearest errors --------------------------------------------------------------------


def test_emd_known_values():
    rng = np.random.default_rng(0)
    gt = random_poses(60, rng)
    assert M.emd(gt, gt, n=100) == pytest.approx(0.0, abs=1e-9)
    shifted = gt.copy()
    shifted[:, :3, 3] += [0.02, 0.0, 0.0]
    assert M.emd(shifted, gt, n=100) == pytest.approx(0.02, abs=1e-9)
    flipped = gt.copy()
    flipped[:, :3, :3] = gt[:, :3, :3] @ RZ_PI
    assert M.emd(flipped, gt, n=100, symmetric=True) == pytest.approx(0.0, abs=1e-9)
    assert M.emd(flipped, gt, n=100, symmetric=False) > 0.5  # other grasps can be nearer
    assert math.isnan(M.emd(np.zeros((0, 4, 4)), gt))


def test_emd_subsampling_deterministic():
    rng = np.random.default_rng(2)
    gen, gt = random_poses(80, rng), random_poses(120, rng)
    a = M.emd(gen, gt, n=30, repeats=3, rng=7)
    assert a == M.emd(gen, gt, n=30, repeats=3, rng=7)
    assert a != M.emd(gen, gt, n=30, repeats=3, rng=8)
    assert a > 0


def test_nearest_errors_hand_case():
    gt = np.stack([pose((0, 0, 0)), pose((0.1, 0, 0), (0, 0, 0.5))])
    gen = np.stack(
        [
            pose((0.003, 0.004, 0), (0.2, 0, 0)),  # nearest gt 0: 5 mm, 0.2 rad
            pose((0.1, 0.01, 0), (0, 0, 0.5 + np.pi)),  # nearest gt 1: 1 cm, pi about z -> 0 if sym
        ]
    )
    t, r = M.nearest_errors(gen, gt)
    np.testing.assert_allclose(t, [0.005, 0.01], atol=1e-12)
    np.testing.assert_allclose(r, [0.2, 0.0], atol=1e-7)
    _, r_ns = M.nearest_errors(gen, gt, symmetric=False)
    np.testing.assert_allclose(r_ns, [0.2, np.pi], atol=1e-7)
    s = M.nearest_error_summary(gen, gt)
    assert s["trans_err_mean"] == pytest.approx(0.0075) and s["rot_err_mean"] == pytest.approx(0.1)
    t0, _ = M.nearest_errors(gen, np.zeros((0, 4, 4)))
    assert t0.shape == (2,) and np.all(np.isnan(t0))


# --- bootstrap --------------------------------------------------------------------------------


def easy_objects(n_obj=6, g=10):
    """Each object: g grasps, the first half succeed; every grasp covers its own gt."""
    objs = []
    for k in range(n_obj):
        gt = spread(g)
        objs.append(M.ObjectEval(f"o{k}", gt.copy(), np.arange(g) < g // 2, gt))
    good = [np.linspace(1, 0, g) for _ in objs]
    bad = [np.linspace(0, 1, g) for _ in objs]
    return objs, good, bad


def test_bootstrap_auc_interval_brackets_the_auc_and_is_seeded():
    objs, good, bad = easy_objects()
    a = M.bootstrap_auc_interval(objs, good, 200, 0, 0.01)
    assert a == M.bootstrap_auc_interval(objs, good, 200, 0, 0.01)
    assert 0.0 <= a["low"] <= a["high"] <= 1.0
    b = M.bootstrap_auc_interval(objs, bad, 200, 0, 0.01)
    assert b["high"] < a["low"]  # a good ranking's interval lies above a reversed one's


def test_bootstrap_auc_difference_self_and_easy():
    objs, good, bad = easy_objects()
    same = M.bootstrap_auc_difference(objs, good, good, n_boot=200, rng=0)
    assert same["mean"] == 0.0 and same["low"] == 0.0 and same["high"] == 0.0
    assert same["p_a_gt_b"] == 0.0 and same["estimate"] == 0.0
    diff = M.bootstrap_auc_difference(objs, good, bad, n_boot=200, rng=0)
    assert diff["p_a_gt_b"] == 1.0 and diff["low"] > 0
    assert diff["estimate"] == pytest.approx(
        M.auc(M.precision_coverage_curve(objs, good)) - M.auc(M.precision_coverage_curve(objs, bad))
    )


def test_bootstrap_auc_difference_deterministic_and_matches_naive():
    rng = np.random.default_rng(5)
    objs = []
    for k in range(5):
        gt = random_poses(40, rng, 0.03)
        gen = random_poses(30 + 5 * k, rng, 0.03)
        objs.append(M.ObjectEval(f"o{k}", gen, rng.random(len(gen)) < 0.5, gt))
    sa = [rng.random(o.n_grasps) for o in objs]
    sb = [rng.random(o.n_grasps) for o in objs]
    r1 = M.bootstrap_auc_difference(objs, sa, sb, n_boot=300, rng=11)
    assert r1 == M.bootstrap_auc_difference(objs, sa, sb, n_boot=300, rng=11)
    assert r1 != M.bootstrap_auc_difference(objs, sa, sb, n_boot=300, rng=12)
    # the weighted-table resample equals recomputing the curve on the resampled object list
    W = M.resample_weights(len(objs), 3, np.random.default_rng(0))
    tab = M.curve_table(objs, sa)
    p, c, _ = tab.weighted(W)
    for w, pi, ci in zip(W, p, c):
        idx = np.repeat(np.arange(len(objs)), w.astype(int))
        cv = M.precision_coverage_curve(
            [objs[i] for i in idx], [sa[i] for i in idx], thresholds=tab.thresholds
        )
        np.testing.assert_allclose(pi, cv["precision"])
        np.testing.assert_allclose(ci, cv["coverage"])


def test_bootstrap_auc_difference_at_evaluation_scale_12x400x1000():
    """A ranking that knows the outcomes against a random one, at the evaluation's size: the
    estimate is the full-set AUC difference, swapping a and b mirrors every number, and the
    resample statistics equal a brute-force bootstrap (each resample's curves recomputed)."""
    rng = np.random.default_rng(0)
    objs, sa, sb = [], [], []
    for k in range(12):
        gt = random_poses(1000, rng, 0.08)
        gen = random_poses(400, rng, 0.08)
        success = rng.random(400) < 0.6
        objs.append(M.ObjectEval(f"o{k}", gen, success, gt))
        sa.append(success + 0.8 * rng.random(400))  # every success above every failure
        sb.append(rng.random(400))
    r = M.bootstrap_auc_difference(objs, sa, sb, n_boot=1000, rng=0)
    direct = M.auc(M.precision_coverage_curve(objs, sa)) - M.auc(
        M.precision_coverage_curve(objs, sb)
    )
    assert r["estimate"] == pytest.approx(direct, rel=1e-12)
    assert r["estimate"] > 0.05 and r["low"] > 0 and r["p_a_gt_b"] == 1.0
    assert r["low"] < r["mean"] < r["high"] and r["low"] < r["estimate"] < r["high"]
    swapped = M.bootstrap_auc_difference(objs, sb, sa, n_boot=1000, rng=0)
    assert swapped["estimate"] == pytest.approx(-r["estimate"], rel=1e-12)
    assert swapped["mean"] == pytest.approx(-r["mean"], rel=1e-12)
    assert swapped["low"] == pytest.approx(-r["high"], rel=1e-12)
    assert swapped["high"] == pytest.approx(-r["low"], rel=1e-12)
    assert swapped["p_a_gt_b"] == 0.0
    # brute force on 100 resamples: the same object draws, curves recomputed on the object lists
    n_boot = 100
    small = M.bootstrap_auc_difference(objs, sa, sb, n_boot=n_boot, rng=5)
    Cs = M.object_coverage_matrices(objs, 0.01, None, True)
    grids = [M.curve_table(objs, s, coverage_matrices=Cs).thresholds for s in (sa, sb)]
    diffs = []
    for w in M.resample_weights(len(objs), n_boot, np.random.default_rng(5)):
        idx = np.repeat(np.arange(len(objs)), w.astype(int))
        sub, cs = [objs[i] for i in idx], [Cs[i] for i in idx]
        aucs = [
            M.auc(
                M.precision_coverage_curve(
                    sub, [s[i] for i in idx], thresholds=grid, coverage_matrices=cs
                )
            )
            for s, grid in zip((sa, sb), grids)
        ]
        diffs.append(aucs[0] - aucs[1])
    diffs = np.array(diffs)
    assert small["mean"] == pytest.approx(diffs.mean(), rel=1e-9)
    lo, hi = np.percentile(diffs, [2.5, 97.5])
    assert small["low"] == pytest.approx(lo, rel=1e-9) and small["high"] == pytest.approx(
        hi, rel=1e-9
    )
    assert small["p_a_gt_b"] == np.mean(diffs > 0)


# --- summarize / plot points -----------------------------------------------------------------


def test_summarize_keys_and_json(hand_object):
    obj, s = hand_object
    rng = np.random.default_rng(0)
    gt = random_poses(50, rng, 0.03)
    other = M.ObjectEval("other", random_poses(20, rng, 0.03), rng.random(20) < 0.5, gt)
    objs = [obj, other]
    rankings = {"disc": [s, rng.random(20)], "none": [np.zeros(4), np.zeros(20)]}
    out = M.summarize(objs, rankings, emd_n=50, emd_repeats=2)
    for name in rankings:
        for key in (
            "auc",
            "auc_rot",
            "coverage",
            "coverage_rot",
            "precision_top1",
            "precision_top10",
            "precision_top100",
            "roc_auc",
        ):
            assert f"{key}/{name}" in out
    for key in ("emd", "trans_err_mean", "rot_err_mean", "success_rate", "n_objects", "n_grasps"):
        assert key in out
    assert all(type(v) is float for v in out.values())
    json.dumps(out, allow_nan=False)
    assert out["coverage/disc"] == out["coverage/none"]
    assert out["coverage_rot/disc"] <= out["coverage/disc"]
    assert out["success_rate"] == pytest.approx((2 + other.success.sum()) / 24)
    assert out["n_grasps"] == 24.0
    assert out == M.summarize(objs, rankings, emd_n=50, emd_repeats=2)

    points = M.curve_points(M.ranking_curves(objs, rankings))
    json.dumps(points, allow_nan=False)
    assert {p["ranking"] for p in points} == {"disc", "none"}
    assert set(points[0]) == {"ranking", "coverage", "precision", "threshold"}
    assert sum(p["ranking"] == "none" for p in points) == 1  # constant scores: one point


def test_summarize_nan_only_where_documented():
    z = np.zeros((0, 4, 4))
    obj = M.ObjectEval("nogt", spread(3), np.array([1, 0, 1], bool), z)
    out = M.summarize([obj], {"r": [np.array([0.3, 0.2, 0.1])]})
    for key in ("auc/r", "coverage/r", "emd", "trans_err_mean", "rot_err_mean"):
        assert math.isnan(out[key])
    assert out["precision_top1/r"] == 1.0 and out["success_rate"] == pytest.approx(2 / 3)
    with pytest.raises(ValueError):
        json.dumps(out, allow_nan=False)


def test_axial_symmetry_ignores_the_roll_and_measures_the_tilt():
    """A round suction cup: any roll about z is the same grasp; the angle is the approach tilt."""
    from opengraspgen.metrics import coverage_matrix, nearest_errors
    from opengraspgen.se3 import so3_exp

    base = np.eye(4)
    rolled = np.eye(4)
    rolled[:3, :3] = so3_exp(np.array([0.0, 0.0, 2.0]))  # 2 rad roll
    tilted = rolled.copy()
    tilted[:3, :3] = so3_exp(np.array([0.3, 0.0, 0.0])) @ rolled[:3, :3]  # + 0.3 rad tilt
    gen, gt = np.stack([rolled, tilted]), base[None]
    _, rot = nearest_errors(gen, gt, "axial")
    assert rot == pytest.approx([0.0, 0.3], abs=1e-9)
    _, rot_flip = nearest_errors(gen, gt, True)
    assert rot_flip[0] == pytest.approx(np.pi - 2.0)  # the half-turn symmetry alone keeps the roll
    cov = coverage_matrix(gen, gt, 0.01, 0.2, "axial")
    assert cov[:, 0].tolist() == [True, False]


def test_roc_auc_known_values_and_ties():
    y = np.array([1, 1, 0, 0], bool)
    assert M.roc_auc(y, np.array([0.9, 0.8, 0.2, 0.1])) == 1.0
    assert M.roc_auc(y, np.array([0.1, 0.2, 0.8, 0.9])) == 0.0
    assert M.roc_auc(y, np.zeros(4)) == 0.5  # all tied: chance
    # one success above both failures, one tied with a failure: (1 + 1 + 1 + 0.5) / 4
    assert M.roc_auc(y, np.array([0.9, 0.5, 0.5, 0.1])) == pytest.approx(0.875)
    assert math.isnan(M.roc_auc(np.ones(3, bool), np.arange(3.0)))
    rng = np.random.default_rng(0)
    yy, ss = rng.random(300) < 0.3, rng.normal(size=300)
    pairs = (ss[yy][:, None] > ss[~yy][None]).mean()  # brute force over every pair (no ties)
    assert M.roc_auc(yy, ss) == pytest.approx(pairs)
    a = M.ObjectEval("a", spread(4), y, spread(2))
    b = M.ObjectEval("b", spread(3), np.ones(3, bool), spread(2))  # one outcome only: left out
    assert M.mean_roc_auc([a, b], [np.array([0.9, 0.8, 0.2, 0.1]), np.zeros(3)]) == 1.0


def _rz(a: float) -> np.ndarray:
    return se3.so3_exp(np.array([0.0, 0.0, a]))


def _rx(a: float) -> np.ndarray:
    return se3.so3_exp(np.array([a, 0.0, 0.0]))


def test_axis_errors_use_the_positives_near_the_tcp_and_the_jaw_symmetry():
    tcp = np.array([0.0, 0.0, 0.1])
    gt = np.stack([np.eye(4), se3.make_pose(_rz(np.pi / 2), (0.0, 0.0, 0.0))])
    # 1: gt 0 turned 180 deg about its approach axis (the same parallel-jaw grasp): 0 error
    # 2: closing axis 30 deg off about the approach axis: 30 deg from gt 0, 60 from gt 1
    # 3: approach tilted 20 deg about the closing axis; TCP moved, still within 1 cm
    # 4: 5 cm away: no near positive
    tilt = se3.make_pose(_rx(np.radians(20)), (0.0, 0.0, 0.0))
    gen = np.stack(
        [
            se3.make_pose(_rz(np.pi), (0.0, 0.0, 0.0)),
            se3.make_pose(_rz(np.radians(30)), (0.0, 0.0, 0.0)),
            tilt,
            se3.make_pose(np.eye(3), (0.05, 0.0, 0.0)),
        ]
    )
    closing, approach = M.axis_errors(gen, gt, tcp, radius=0.04)
    np.testing.assert_allclose(np.degrees(closing[:3]), [0.0, 30.0, 0.0], atol=1e-6)
    np.testing.assert_allclose(np.degrees(approach[:3]), [0.0, 0.0, 20.0], atol=1e-6)
    assert np.isnan(closing[3]) and np.isnan(approach[3])
    s = M.axis_error_summary(closing, approach, {"first": np.array([1, 0, 0, 0], bool)})
    assert s["near_share"] == 0.75 and s["first/share"] == 0.25
    assert s["closing_err_median_deg"] == pytest.approx(0.0, abs=1e-6)
    assert s["closing_within15_share"] == pytest.approx(2 / 3)
    assert s["first/approach_err_median_deg"] == pytest.approx(0.0, abs=1e-6)
