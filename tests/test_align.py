"""Turning generated grasps onto the cloud's normals (opengraspgen.deploy.align)."""

import dataclasses

import numpy as np
import pytest
import trimesh

from opengraspgen.deploy.align import DEFAULT, align_grasps, estimate_normals
from opengraspgen.grippers import load_description
from opengraspgen.se3 import make_pose

PANDA = load_description("franka_panda")
TCP = np.asarray(PANDA.grasp_center, dtype=np.float64)


def rot_z(deg: float) -> np.ndarray:
    a = np.deg2rad(deg)
    return np.array([[np.cos(a), -np.sin(a), 0.0], [np.sin(a), np.cos(a), 0.0], [0.0, 0.0, 1.0]])


def box_cloud(extents=(0.05, 0.08, 0.06), n=2048, seed=0) -> np.ndarray:
    """A box centred on the TCP of the identity grasp: its 5 cm faces are normal to +-x."""
    box = trimesh.creation.box(extents=extents)
    box.apply_translation(TCP)
    return np.asarray(trimesh.sample.sample_surface(box, n, seed=seed)[0])


def turned(deg: float) -> np.ndarray:
    """The identity grasp turned about its approach axis through its TCP."""
    R = rot_z(deg)
    return make_pose(R, TCP - R @ TCP)


@pytest.mark.parametrize("deg", [10.0, -20.0, 35.0])
def test_a_grasp_closing_off_the_face_normal_is_turned_back_about_its_approach(deg):
    r = align_grasps(box_cloud(), turned(deg)[None], PANDA, DEFAULT)
    assert np.rad2deg(r.yaw[0]) == pytest.approx(-deg, abs=1e-6)
    np.testing.assert_allclose(r.poses[0, :3, 0], (1.0, 0.0, 0.0), atol=1e-9)  # the face normal
    np.testing.assert_allclose(r.poses[0, :3, 2], (0.0, 0.0, 1.0), atol=1e-9)  # approach kept
    tcp = r.poses[0, :3, :3] @ TCP + r.poses[0, :3, 3]
    np.testing.assert_allclose(tcp, TCP, atol=1e-12)  # the TCP stays where it was
    assert r.score_before[0] == pytest.approx(np.cos(np.deg2rad(deg)), abs=0.02)
    assert r.score_after[0] > 0.99


def test_an_antipodal_grasp_is_left_alone_and_a_turn_beyond_max_yaw_is_not_made():
    r = align_grasps(box_cloud(), np.eye(4)[None], PANDA, DEFAULT)
    assert r.yaw[0] == 0.0
    np.testing.assert_allclose(r.poses[0], np.eye(4), atol=1e-12)
    small = dataclasses.replace(DEFAULT, max_yaw=np.deg2rad(10.0))
    r = align_grasps(box_cloud(), turned(30.0)[None], PANDA, small)
    assert np.rad2deg(r.yaw[0]) == pytest.approx(-10.0)  # as far as it may, towards the normal


def test_grasps_with_nothing_between_the_pads_and_suction_grasps_are_unchanged():
    far = make_pose(rot_z(20.0), (0.5, 0.0, 0.0))  # the box is 50 cm away
    r = align_grasps(box_cloud(), far[None], PANDA, DEFAULT)
    assert r.yaw[0] == 0.0 and np.isnan(r.score_before[0]) and np.isnan(r.score_after[0])
    np.testing.assert_allclose(r.poses[0], far)
    cup = load_description("suction_30mm")
    r = align_grasps(box_cloud(), turned(20.0)[None], cup, DEFAULT)
    np.testing.assert_allclose(r.poses[0], turned(20.0))


def test_pca_normals_of_a_box_face_are_the_face_normal():
    pts = box_cloud(n=4000)
    n = estimate_normals(pts, 16)
    face = np.abs(pts[:, 0] - TCP[0] - 0.025) < 1e-9  # the +x face
    inner = face & (np.abs(pts[:, 1]) < 0.03) & (np.abs(pts[:, 2] - TCP[2]) < 0.02)
    assert inner.sum() > 50
    np.testing.assert_allclose(np.abs(n[inner, 0]), 1.0, atol=1e-6)


def test_the_turns_are_tried_smallest_first_and_bad_params_are_refused():
    p = dataclasses.replace(DEFAULT, max_yaw=np.deg2rad(10.0), yaw_step=np.deg2rad(5.0))
    np.testing.assert_allclose(np.rad2deg(p.yaws), [0, 5, -5, 10, -10])
    with pytest.raises(ValueError, match="contact_band"):
        align_grasps(box_cloud(), np.eye(4)[None], PANDA, dataclasses.replace(p, contact_band=0))


def test_the_bench_pairs_units_and_its_interval_brackets_the_pooled_difference():
    from types import SimpleNamespace

    from opengraspgen.metrics import paired_rate_difference

    def units(*succ):
        return [SimpleNamespace(success=np.array(s, bool)) for s in succ]

    a = units([1, 1, 0, 0], [1, 0], [1, 1, 1, 1])
    b = units([1, 0, 0, 0], [0, 0], [1, 1, 1, 0])
    d = paired_rate_difference([u.success for u in a], [u.success for u in b], 500, 0)
    assert d["estimate"] == pytest.approx(3 / 10)  # 7 of 10 held against 4 of 10
    assert d["low"] <= d["estimate"] <= d["high"] and d["low"] > 0  # every unit gains
    same = paired_rate_difference([u.success for u in a], [u.success for u in a], 100, 0)
    assert same == {"estimate": 0.0, "low": 0.0, "high": 0.0}
