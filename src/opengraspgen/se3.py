"""SO(3) / SE(3) maths in NumPy, batched over leading axes.

Conventions: rotation vectors are the SO(3) log map (axis * angle, |omega| <= pi); quaternions are
(w, x, y, z); poses are 4x4 homogeneous matrices acting on column vectors.
"""

from __future__ import annotations

import numpy as np

_EPS = 1e-9


def skew(v: np.ndarray) -> np.ndarray:
    """(..., 3) -> (..., 3, 3) cross-product matrix."""
    v = np.asarray(v, dtype=np.float64)
    z = np.zeros(v.shape[:-1])
    return np.stack(
        [
            np.stack([z, -v[..., 2], v[..., 1]], -1),
            np.stack([v[..., 2], z, -v[..., 0]], -1),
            np.stack([-v[..., 1], v[..., 0], z], -1),
        ],
        -2,
    )


def so3_exp(omega: np.ndarray) -> np.ndarray:
    """Rodrigues: rotation vector (..., 3) -> rotation matrix (..., 3, 3)."""
    omega = np.asarray(omega, dtype=np.float64)
    theta = np.linalg.norm(omega, axis=-1)[..., None, None]
    K = skew(omega)
    small = theta < 1e-6
    safe = np.where(small, 1.0, theta)
    # Taylor expansions near 0 keep the result smooth and exact to float precision.
    a = np.where(small, 1.0 - theta**2 / 6.0, np.sin(safe) / safe)
    b = np.where(small, 0.5 - theta**2 / 24.0, (1.0 - np.cos(safe)) / safe**2)
    eye = np.broadcast_to(np.eye(3), K.shape)
    return eye + a * K + b * (K @ K)


def so3_log(R: np.ndarray) -> np.ndarray:
    """Rotation matrix (..., 3, 3) -> rotation vector (..., 3) with |omega| <= pi.

    Goes through the quaternion, which is numerically stable for every angle including pi.
    """
    q = mat_to_quat(R)
    return quat_to_rotvec(q)


def quat_to_rotvec(q: np.ndarray) -> np.ndarray:
    """Unit quaternion (w, x, y, z) (..., 4) -> rotation vector (..., 3), |omega| <= pi."""
    q = np.asarray(q, dtype=np.float64)
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    q = np.where(q[..., :1] < 0, -q, q)  # w >= 0  =>  angle in [0, pi]
    w = np.clip(q[..., 0], -1.0, 1.0)
    v = q[..., 1:]
    s = np.linalg.norm(v, axis=-1)
    angle = 2.0 * np.arctan2(s, w)
    small = s < 1e-8
    # angle / sin(angle/2) -> 2 as s -> 0
    scale = np.where(small, 2.0 / np.maximum(w, _EPS), angle / np.where(small, 1.0, s))
    return v * scale[..., None]


def mat_to_quat(R: np.ndarray) -> np.ndarray:
    """Rotation matrix (..., 3, 3) -> unit quaternion (w, x, y, z) with w >= 0."""
    R = np.asarray(R, dtype=np.float64)
    m00, m11, m22 = R[..., 0, 0], R[..., 1, 1], R[..., 2, 2]
    # Shepperd's method: pick the largest of the four squared components for stability.
    t = np.stack(
        [1 + m00 + m11 + m22, 1 + m00 - m11 - m22, 1 - m00 + m11 - m22, 1 - m00 - m11 + m22], -1
    )
    k = np.argmax(t, axis=-1)
    q = np.empty(R.shape[:-2] + (4,))
    r = R
    cands = [
        np.stack(
            [
                t[..., 0],
                r[..., 2, 1] - r[..., 1, 2],
                r[..., 0, 2] - r[..., 2, 0],
                r[..., 1, 0] - r[..., 0, 1],
            ],
            -1,
        ),
        np.stack(
            [
                r[..., 2, 1] - r[..., 1, 2],
                t[..., 1],
                r[..., 0, 1] + r[..., 1, 0],
                r[..., 0, 2] + r[..., 2, 0],
            ],
            -1,
        ),
        np.stack(
            [
                r[..., 0, 2] - r[..., 2, 0],
                r[..., 0, 1] + r[..., 1, 0],
                t[..., 2],
                r[..., 1, 2] + r[..., 2, 1],
            ],
            -1,
        ),
        np.stack(
            [
                r[..., 1, 0] - r[..., 0, 1],
                r[..., 0, 2] + r[..., 2, 0],
                r[..., 1, 2] + r[..., 2, 1],
                t[..., 3],
            ],
            -1,
        ),
    ]
    for i in range(4):
        sel = k == i
        q[sel] = cands[i][sel]
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    return np.where(q[..., :1] < 0, -q, q)


def quat_to_mat(q: np.ndarray) -> np.ndarray:
    """Quaternion (w, x, y, z) (..., 4) -> rotation matrix (..., 3, 3). Normalises first."""
    q = np.asarray(q, dtype=np.float64)
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    return np.stack(
        [
            np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
            np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
            np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1),
        ],
        -2,
    )


def make_pose(R: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Rotation (..., 3, 3) and translation (..., 3) -> pose (..., 4, 4)."""
    R = np.asarray(R, dtype=np.float64)
    t = np.asarray(t, dtype=np.float64)
    shape = np.broadcast_shapes(R.shape[:-2], t.shape[:-1])
    T = np.zeros(shape + (4, 4))
    T[..., :3, :3] = R
    T[..., :3, 3] = t
    T[..., 3, 3] = 1.0
    return T


def invert_pose(T: np.ndarray) -> np.ndarray:
    """Inverse of rigid transforms (..., 4, 4), exploiting R^-1 = R^T."""
    T = np.asarray(T, dtype=np.float64)
    Rt = np.swapaxes(T[..., :3, :3], -1, -2)
    return make_pose(Rt, -(Rt @ T[..., :3, 3:4])[..., 0])


def transform_points(T: np.ndarray, p: np.ndarray) -> np.ndarray:
    """Apply pose (4, 4) to points (N, 3)."""
    return p @ T[:3, :3].T + T[:3, 3]


def pose_to_pq(T: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Pose (..., 4, 4) -> (position (..., 3), quaternion wxyz (..., 4))."""
    return T[..., :3, 3].copy(), mat_to_quat(T[..., :3, :3])


def pq_to_pose(p: np.ndarray, q: np.ndarray) -> np.ndarray:
    """(position (..., 3), quaternion wxyz (..., 4)) -> pose (..., 4, 4)."""
    return make_pose(quat_to_mat(q), p)


def pose_to_vec6(T: np.ndarray) -> np.ndarray:
    """Pose (..., 4, 4) -> [t, omega] (..., 6) with omega the SO(3) log map."""
    return np.concatenate([T[..., :3, 3], so3_log(T[..., :3, :3])], -1)


def vec6_to_pose(x: np.ndarray) -> np.ndarray:
    """[t, omega] (..., 6) -> pose (..., 4, 4)."""
    return make_pose(so3_exp(x[..., 3:]), x[..., :3])


def rotation_angle(R: np.ndarray) -> np.ndarray:
    """Geodesic angle of rotation matrices (..., 3, 3), in [0, pi]."""
    return np.linalg.norm(so3_log(R), axis=-1)


def random_rotations(n: int, rng: np.random.Generator) -> np.ndarray:
    """n rotations uniform on SO(3) (Haar), via normalised Gaussian quaternions."""
    q = rng.normal(size=(n, 4))
    return quat_to_mat(q)


def rotation_from_z(z: np.ndarray, x_hint: np.ndarray | None = None) -> np.ndarray:
    """A rotation whose third column is the unit vector z (and whose first column is as close
    as possible to x_hint, default an arbitrary perpendicular). Shapes (..., 3) -> (..., 3, 3)."""
    z = np.asarray(z, dtype=np.float64)
    z = z / np.linalg.norm(z, axis=-1, keepdims=True)
    if x_hint is None:
        a = np.where(np.abs(z[..., :1]) < 0.9, np.array([1.0, 0, 0]), np.array([0, 1.0, 0]))
    else:
        a = np.broadcast_to(np.asarray(x_hint, dtype=np.float64), z.shape)
    x = a - np.sum(a * z, -1, keepdims=True) * z
    x = x / np.linalg.norm(x, axis=-1, keepdims=True)
    y = np.cross(z, x)
    return np.stack([x, y, z], -1)
