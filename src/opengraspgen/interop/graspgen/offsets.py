"""GraspGen's asset -> gripper-convention offsets: parsed, checked, applied."""

from __future__ import annotations

import numpy as np
import trimesh.transformations as tra

from opengraspgen.interop.graspgen.format import FRANKA_PANDA_FORK_QUAT_XYZW


def _signed_permutation(r: np.ndarray) -> bool:
    return bool(
        np.isin(r, (-1.0, 0.0, 1.0)).all()
        and (np.abs(r).sum(axis=0) == 1).all()
        and (np.abs(r).sum(axis=1) == 1).all()
    )


def offset_from_yaml(value) -> np.ndarray:
    """GraspGen's `[[x, y, z], [qx, qy, qz, qw]]` (or a flat 16-list / 4x4) as a 4x4 matrix, as
    `grasp_gen.robot.parse_offset_transform_from_yaml` builds it (quaternion normalised). A
    rotation within 1e-6 of a signed axis permutation is snapped to it exactly."""
    if isinstance(value, (list, tuple)) and len(value) == 2:
        trans, quat = value
        if len(trans) != 3 or len(quat) != 4:
            raise ValueError(f"offset must be [[x, y, z], [qx, qy, qz, qw]], got {value!r}")
        q = [float(v) for v in quat]
        m = tra.quaternion_matrix([q[3], q[0], q[1], q[2]])
        m[:3, 3] = [float(t) for t in trans]
    else:
        m = np.asarray(value, dtype=np.float64).reshape(4, 4)
    R = m[:3, :3]
    if not (
        np.isfinite(m).all()
        and np.allclose(m[3], [0, 0, 0, 1])
        and np.allclose(R.T @ R, np.eye(3), atol=1e-6)
        and np.linalg.det(R) > 0
    ):
        raise ValueError(f"offset {value!r} is not a rigid transform")
    r = np.round(m[:3, :3])
    if _signed_permutation(r) and np.abs(m[:3, :3] - r).max() < 1e-6:
        m[:3, :3] = r + 0.0
    m[3] = [0.0, 0.0, 0.0, 1.0]
    return m


def offset_to_yaml(offset: np.ndarray) -> list[list[float]]:
    """The inverse of `offset_from_yaml`: `[[x, y, z], [qx, qy, qz, qw]]`."""
    w, x, y, z = tra.quaternion_from_matrix(offset)
    if w < 0:
        w, x, y, z = -w, -x, -y, -z
    return [[float(v) + 0.0 for v in offset[:3, 3]], [float(v) + 0.0 for v in (x, y, z, w)]]


FRANKA_PANDA_FORK_OFFSET = offset_from_yaml([[0.0, 0.0, 0.0], list(FRANKA_PANDA_FORK_QUAT_XYZW)])
NAMED_OFFSETS = {"identity": np.eye(4), "franka_panda": FRANKA_PANDA_FORK_OFFSET}


def parse_offset(text: str) -> np.ndarray:
    """CLI form: a name in NAMED_OFFSETS or 'x,y,z,qx,qy,qz,qw'."""
    if text in NAMED_OFFSETS:
        return NAMED_OFFSETS[text].copy()
    try:
        v = [float(s) for s in text.split(",")]
    except ValueError:
        v = []
    if len(v) != 7:
        names = ", ".join(sorted(NAMED_OFFSETS))
        raise ValueError(f"--gripper-offset {text!r}: give one of {names} or x,y,z,qx,qy,qz,qw")
    return offset_from_yaml([v[:3], v[3:]])


def apply_offset(poses: np.ndarray, offset: np.ndarray | None) -> np.ndarray:
    """poses @ offset, (N,4,4). Exact (no rounding, no sign change of zeros) when the offset is a
    signed axis permutation without translation: columns are moved and negated, not summed."""
    poses = np.asarray(poses, dtype=np.float64)
    if offset is None:
        return poses.copy()
    offset = np.asarray(offset, dtype=np.float64)
    rot = offset[:3, :3]
    if _signed_permutation(rot) and not offset[:3, 3].any():
        out = poses.copy()
        for j in range(3):
            k = int(np.flatnonzero(rot[:, j])[0])
            col = poses[:, :3, k]
            out[:, :3, j] = col if rot[k, j] > 0 else -col
        return out
    return poses @ offset


def invert_offset(offset: np.ndarray | None) -> np.ndarray | None:
    if offset is None:
        return None
    offset = np.asarray(offset, dtype=np.float64)
    inv = np.eye(4)
    inv[:3, :3] = offset[:3, :3].T
    inv[:3, 3] = -offset[:3, :3].T @ offset[:3, 3]
    if not offset[:3, 3].any():
        inv[:3, 3] = 0.0
    return inv
