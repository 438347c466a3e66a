"""The labels' floors (`label_floors`, reported by evaluate and `bench.metric_floors`): contact pairs found from the rolls, and a pair never scored against
its own rolls."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from opengraspgen.label_floors import contact_pairs, leave_pair_out_closing, oracle_draw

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
    from opengraspgen.label_floors import summarise

    assert set(summarise(np.zeros(0)).values()) == {None}
    assert summarise(np.array([5.0, 12.0, 20.0]))["closing_within10_share"] == pytest.approx(
        1 / 3, abs=1e-3
    )
