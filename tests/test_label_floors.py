"""The labels' floors (`labels.floors`, reported by evaluate and `experiments.metric_floors`): contact pairs found from the rolls, and a pair never scored against
its own rolls."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from opengraspgen.labels.floors import contact_pairs, leave_pair_out_closing, oracle_draw

TCP = np.array([0.0, 0.0, 0.1])  # grasp centre 10 cm along the approach axis (z)


def rolls(tcp_world: np.ndarray, closing_yaw_deg: float, n: int) -> np.ndarray:
    """n grasps rolled about one closing axis (the frame's x, yawed in the world), same TCP."""
    base = Rotation.from_euler("z", closing_yaw_deg, degrees=True)
    out = np.tile(np.eye(4), (n, 1, 1))
    for k in range(n):
        R = (base * Rotation.from_euler("x", 360.0 * k / n, degrees=True)).as_matrix()
        out[k, :3, :3] = R
        out[k, :3, 3] = tcp_world - R @ TCP
    return out


def test_rolls_of_a_pair_are_one_pair_and_are_left_out_together():
    a = rolls(np.zeros(3), 0.0, 4)
    b = rolls(np.array([0.005, 0.0, 0.0]), 20.0, 3)  # 5 mm away, closing axis 20 deg off
    poses = np.concatenate([a, b])
    labels = contact_pairs(poses, TCP)
    assert len(set(labels[:4])) == 1 and len(set(labels[4:])) == 1 and labels[0] != labels[4]
    # the grasp's own rolls (0 deg) never count: each pair is scored against the other
    np.testing.assert_allclose(np.degrees(leave_pair_out_closing(poses, labels, TCP)), 20.0)


def test_a_lone_pair_has_no_floor_and_the_oracle_needs_two_halves():
    poses = rolls(np.zeros(3), 0.0, 4)
    labels = contact_pairs(poses, TCP)
    assert np.isnan(leave_pair_out_closing(poses, labels, TCP)).all()
    assert oracle_draw(poses, labels, 5, np.random.default_rng(0), TCP, True) is None


def test_summarise_without_near_grasps_is_none_not_a_warning():
    from opengraspgen.labels.floors import summarise

    assert set(summarise(np.zeros(0)).values()) == {None}
    assert summarise(np.array([5.0, 12.0, 20.0]))["closing_within10_share"] == pytest.approx(
        1 / 3, abs=1e-3
    )


def test_coverage_profile_counts_a_roll_off_the_labels_grid_only_at_the_tcp():
    """`experiments.coverage`: a grasp closing on a positive's contacts but rolled 15° about its closing
    axis has its base 2.6 cm from the positive's: covered at the TCP, not at the base, while a
    3° roll (base 5 mm away) is covered at both."""
    from experiments.coverage import coverage_profile

    positive = rolls(np.zeros(3), 0.0, 1)
    near, off = rolls(np.zeros(3), 0.0, 120)[[1]], rolls(np.zeros(3), 0.0, 24)[[1]]  # 3°, 15°
    p = coverage_profile(np.concatenate([off, near]), positive, TCP, [1, 2, 5])
    assert p[1] == {
        "coverage": 0.0,
        "coverage_tcp": 1.0,
        "near_share": 0.0,
        "near_tcp_share": 1.0,
        "near_given_tcp": 0.0,
    }
    assert p[2]["coverage"] == 1.0 and p[2]["near_share"] == 0.5 and p[2]["near_given_tcp"] == 0.5
    assert p[5] == p[2]  # a count above the grasps scores all of them
    far = positive.copy()
    far[:, :3, 3] += 0.05
    assert np.isnan(coverage_profile(far, positive, TCP, [1])[1]["near_given_tcp"])


def test_the_coverage_oracle_scores_one_half_of_the_pairs_against_the_other():
    from experiments.coverage import oracle_grasps

    pairs = [rolls(np.array([0.002 * k, 0.0, 0.0]), 10.0 * k, 3) for k in range(8)]
    poses = np.concatenate(pairs)
    a, b = oracle_grasps(poses, TCP, np.random.default_rng(1))
    assert len(a) + len(b) == len(poses) and len(a) % 3 == 0 and len(b) % 3 == 0
    from opengraspgen.metrics import tcp_points

    ta, tb = (tcp_points(h, TCP).round(6) for h in (a, b))
    assert not {tuple(t) for t in ta} & {tuple(t) for t in tb}  # no pair in both halves
    assert oracle_grasps(pairs[0], TCP, np.random.default_rng(0)) is None  # one pair: no halves
