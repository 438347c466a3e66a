"""Refinement of generated grasps against the observed cloud (opengraspgen.deploy.refine)."""

import dataclasses

import numpy as np
import pytest
import trimesh

from opengraspgen.deploy.cloud_filter import CloudFilterParams, filter_grasps
from opengraspgen.deploy.refine import DEFAULT, RefineParams, refine_grasps
from opengraspgen.grippers import load_description
from opengraspgen.se3 import make_pose, random_rotations

PANDA = load_description("franka_panda")
PAD_Z = float(np.mean(PANDA.pad_z))


def cube_cloud(centre=(0.0, 0.0, PAD_Z), size=0.04, n=3000, seed=0) -> np.ndarray:
    box = trimesh.creation.box(extents=(size, size, size))
    box.apply_translation(centre)
    return np.asarray(trimesh.sample.sample_surface(box, n, seed=seed)[0])


def test_a_grasp_too_deep_is_backed_off_until_the_open_gripper_clears_the_cloud():
    pts = cube_cloud()
    deep = make_pose(np.eye(3), (0.0, 0.0, 0.03))  # 3 cm too deep: the palm is in the cube
    r = refine_grasps(pts, deep[None], PANDA, DEFAULT)
    assert r.clear[0]
    # the palm's top (z = 0.066, less the 3 mm margin) must come back below the cube's bottom
    # face at PAD_Z - 0.02 = 0.0834: d >= 0.066 + 0.03 - 0.003 - 0.0834 = 9.6 mm, 10 mm on the grid
    assert r.backoff[0] == pytest.approx(0.010)
    np.testing.assert_allclose(r.poses[0, :3, :3], np.eye(3))  # orientation untouched
    np.testing.assert_allclose(r.poses[0, :3, 3], (0.0, 0.0, 0.02), atol=1e-12)
    # the refined grasp passes the filter's collision test with the same margin
    f = CloudFilterParams(margin=DEFAULT.margin, max_points_inside=0, min_points_between=1)
    assert not filter_grasps(pts, deep[None], PANDA, f).keep[0]
    assert filter_grasps(pts, r.poses, PANDA, f).keep[0]


def test_an_off_centre_grasp_is_centred_on_the_points_between_the_pads():
    pts = cube_cloud()
    off = make_pose(np.eye(3), (0.012, 0.0, 0.0))  # cube spans x in [-0.032, 0.008] of the grasp
    r = refine_grasps(pts, off[None], PANDA, DEFAULT)
    assert r.shift[0] == pytest.approx(-0.012, abs=1e-3)
    assert r.backoff[0] == 0.0 and r.clear[0]
    np.testing.assert_allclose(r.poses[0, :3, 3], (0.0, 0.0, 0.0), atol=1e-3)
    no_centre = refine_grasps(pts, off[None], PANDA, dataclasses.replace(DEFAULT, centre=False))
    np.testing.assert_allclose(no_centre.poses[0], off)


def test_a_good_grasp_is_left_alone_and_a_hopeless_one_is_not_backed_off():
    pts = cube_cloud()
    good = np.eye(4)
    # an 8 cm cube does not fit the 8 cm opening: the fingers are in it at every retreat
    big = cube_cloud(size=0.09)
    r = refine_grasps(pts, good[None], PANDA, DEFAULT)
    np.testing.assert_allclose(r.poses[0], good, atol=1e-12)
    assert r.clear[0]
    r = refine_grasps(big, good[None], PANDA, DEFAULT)
    assert not r.clear[0] and r.backoff[0] == 0.0


def test_refinement_commutes_with_a_rigid_motion_of_cloud_and_grasps():
    rng = np.random.default_rng(3)
    pts = cube_cloud(seed=3)
    grasps = np.stack(
        [make_pose(np.eye(3), (dx, 0.0, dz)) for dx, dz in ((0.01, 0.01), (-0.005, 0.02), (0, 0))]
    )
    T = make_pose(random_rotations(1, rng)[0], rng.normal(size=3) * 0.1)
    a = refine_grasps(pts, grasps, PANDA, DEFAULT)
    b = refine_grasps(pts @ T[:3, :3].T + T[:3, 3], T[None] @ grasps, PANDA, DEFAULT)
    np.testing.assert_allclose(b.poses, T[None] @ a.poses, atol=1e-9)
    np.testing.assert_array_equal(a.clear, b.clear)


def test_suction_grasps_and_bad_params():
    cup = load_description("suction_30mm")
    g = make_pose(np.eye(3), (0.0, 0.0, 0.01))[None]
    np.testing.assert_array_equal(refine_grasps(cube_cloud(), g, cup, DEFAULT).poses, g)
    with pytest.raises(ValueError, match="step"):
        refine_grasps(cube_cloud(), g, PANDA, dataclasses.replace(DEFAULT, step=0.0))
    assert RefineParams(True, 0.02, 0.005, 0.002, 0.003, 1).offsets.tolist() == pytest.approx(
        [0.0, 0.002, 0.004]
    )


def test_offset_counts_match_a_brute_force_count():
    from opengraspgen.deploy.refine import _counts_at_offsets

    rng = np.random.default_rng(5)
    g = rng.uniform(-0.12, 0.15, (16, 60, 3))  # 60 points in each of 16 grasp frames
    offsets = DEFAULT.offsets
    boxes = PANDA.open_collision_boxes()
    between = PANDA.closing_region()

    def brute(box, m):
        lo, hi = np.asarray(box.lo) + m, np.asarray(box.hi) - m
        z = g[..., 2:3] + offsets
        xy = (g[..., 0] > lo[0]) & (g[..., 0] < hi[0]) & (g[..., 1] > lo[1]) & (g[..., 1] < hi[1])
        return (xy[..., None] & (z > lo[2]) & (z < hi[2])).sum(1)

    np.testing.assert_array_equal(
        _counts_at_offsets(g, (between,), offsets, 0.0), brute(between, 0)
    )
    fast = _counts_at_offsets(g, boxes, offsets, 0.003)
    np.testing.assert_array_equal(fast, sum(brute(b, 0.003) for b in boxes))
    assert (fast == 0).any() and (fast > 0).any()


def test_filter_then_refine_keeps_the_refined_grasps_the_filter_kept_before_refinement():
    """evaluate's `filter_then_refine/` set: grasp i of a refined unit is grasp i of the raw one;
    the filter decides on the raw poses, the outcomes are those of the refined poses."""
    from opengraspgen.evaluation.evaluate import Unit, filter_then_refine
    from opengraspgen.learning.views import Example

    pts = cube_cloud()
    ex = Example(pts.astype(np.float32), np.eye(4), None)  # kappa 1, cloud frame = mesh frame
    raw_poses = np.stack([np.eye(4), make_pose(np.eye(3), (0.0, 0.0, 0.03))])  # good; too deep
    refined_poses = refine_grasps(pts, raw_poses, PANDA, DEFAULT).poses
    gt = raw_poses[:1]
    raw = Unit(
        "cube",
        "complete",
        "procedural",
        raw_poses,
        np.array([1, 2], np.int8),
        np.array([0.5, 0.1]),
        gt,
        ex,
    )
    refined = dataclasses.replace(raw, poses=refined_poses, outcome=np.array([1, 1], np.int8))
    f = CloudFilterParams(margin=DEFAULT.margin, max_points_inside=0, min_points_between=1)
    keep = filter_grasps(pts, raw_poses, PANDA, f).keep
    assert keep.tolist() == [True, False]  # the deep grasp fails the filter on its raw pose ...
    assert filter_grasps(pts, refined_poses, PANDA, f).keep.all()  # ... not on its refined one
    (unit,), kept = filter_then_refine([raw], [refined], [keep])
    assert kept == 0.5  # the filter decided before refinement
    np.testing.assert_array_equal(unit.poses, refined_poses[:1])
    np.testing.assert_array_equal(unit.outcome, [1])
    np.testing.assert_array_equal(unit.gen_score, [0.5])
    other = dataclasses.replace(refined, kind="partial")
    with pytest.raises(ValueError, match="does not match"):
        filter_then_refine([raw], [other], [keep])
