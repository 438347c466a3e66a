import numpy as np
import pytest

from opengraspgen import se3


@pytest.fixture
def rng():
    return np.random.default_rng(0)


def test_exp_log_round_trip(rng):
    omega = rng.normal(size=(500, 3))
    omega *= (rng.uniform(0, np.pi - 1e-6, size=500) / np.linalg.norm(omega, axis=1))[:, None]
    back = se3.so3_log(se3.so3_exp(omega))
    np.testing.assert_allclose(back, omega, atol=1e-9)


def test_log_at_pi_and_identity():
    R = se3.so3_exp(np.array([0.0, np.pi, 0.0]))
    w = se3.so3_log(R)
    assert np.isclose(np.linalg.norm(w), np.pi)
    np.testing.assert_allclose(se3.so3_exp(w), R, atol=1e-12)
    np.testing.assert_allclose(se3.so3_log(np.eye(3)), 0.0, atol=1e-12)
    small = np.array([1e-9, -2e-9, 3e-9])
    np.testing.assert_allclose(se3.so3_log(se3.so3_exp(small)), small, atol=1e-15)


def test_quaternion_round_trip_and_convention(rng):
    R = se3.random_rotations(300, rng)
    assert np.allclose(np.linalg.det(R), 1.0)
    np.testing.assert_allclose(
        R @ np.swapaxes(R, 1, 2), np.broadcast_to(np.eye(3), R.shape), atol=1e-12
    )
    q = se3.mat_to_quat(R)
    assert np.all(q[:, 0] >= 0)
    np.testing.assert_allclose(se3.quat_to_mat(q), R, atol=1e-12)
    # (w, x, y, z): 90 degrees about z maps x to y
    qz = np.array([np.cos(np.pi / 4), 0, 0, np.sin(np.pi / 4)])
    np.testing.assert_allclose(se3.quat_to_mat(qz) @ [1, 0, 0], [0, 1, 0], atol=1e-12)


def test_pose_inverse_and_vec6(rng):
    T = se3.make_pose(se3.random_rotations(50, rng), rng.normal(size=(50, 3)))
    np.testing.assert_allclose(
        T @ se3.invert_pose(T), np.broadcast_to(np.eye(4), T.shape), atol=1e-12
    )
    np.testing.assert_allclose(se3.vec6_to_pose(se3.pose_to_vec6(T)), T, atol=1e-9)
    p, q = se3.pose_to_pq(T)
    np.testing.assert_allclose(se3.pq_to_pose(p, q), T, atol=1e-12)


def test_rotation_from_z(rng):
    z = rng.normal(size=(100, 3))
    R = se3.rotation_from_z(z)
    np.testing.assert_allclose(R[..., 2], z / np.linalg.norm(z, axis=1, keepdims=True), atol=1e-12)
    assert np.allclose(np.linalg.det(R), 1.0)
