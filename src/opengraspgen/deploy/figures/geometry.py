"""The gripper marker's geometry: boxes of the fingers and palm for a pose, and their triangles."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from opengraspgen.deploy.figures.style import MARKER_WIDTH
from opengraspgen.grippers import GripperDescription


def gripper_segments(gripper: GripperDescription) -> np.ndarray:
    """(S, 2, 3) wireframe segments of the fully open gripper in its base frame.

    Parallel jaw: stem (origin -> finger base), crossbar (between the inner finger faces at the
    bottom of the finger box), and the two fingers (inner face, finger bottom -> finger top).
    Suction: a stem to the top of the cup, the cup's outline, and its lip as a 12-gon."""
    if gripper.kind == "suction":
        d, r = gripper.depth, gripper.max_opening / 2
        h = gripper.cup.height if gripper.cup is not None else 0.0
        ang = 2 * np.pi * np.arange(13) / 12
        lip = np.stack([r * np.cos(ang), r * np.sin(ang), np.full(13, d)], 1)
        ring = np.stack([lip[:-1], lip[1:]], 1)  # the lip as a 12-gon
        stem = np.array(
            [[[0, 0, 0], [0, 0, d - h]], [[-r, 0, d], [0, 0, d - h]], [[r, 0, d], [0, 0, d - h]]]
        )
        return np.concatenate([stem, ring]).astype(np.float64)
    pos, neg = gripper.finger_boxes()
    x_pos, x_neg = pos.lo[0], neg.hi[0]  # inner faces of the +x and -x fingers
    y = float(pos.center[1])
    z0, z1 = pos.lo[2], pos.hi[2]  # finger base and fingertip heights
    return np.array(
        [
            [[0, y, 0], [0, y, z0]],  # stem
            [[x_neg, y, z0], [x_pos, y, z0]],  # crossbar
            [[x_pos, y, z0], [x_pos, y, z1]],  # +x finger
            [[x_neg, y, z0], [x_neg, y, z1]],  # -x finger
        ],
        dtype=np.float64,
    )


def _transform(poses: np.ndarray, pts: np.ndarray) -> np.ndarray:
    """Base-frame points (..., 3) under each pose (G,4,4): (G, ..., 3)."""
    poses = np.asarray(poses, dtype=np.float64).reshape(-1, 4, 4)
    flat = pts.reshape(-1, 3)
    out = np.einsum("gij,kj->gki", poses[:, :3, :3], flat) + poses[:, None, :3, 3]
    return out.reshape((len(poses), *pts.shape))


def gripper_lines(gripper: GripperDescription, poses: np.ndarray) -> np.ndarray:
    """(G, S, 2, 3) wireframe segments of each grasp (base-frame poses (G,4,4)), object frame."""
    return _transform(poses, gripper_segments(gripper))


# corners of a box by bits (x: 1, y: 2, z: 4 set = the high side); its six faces as quads
_BOX_FACES = np.array(
    [[0, 2, 6, 4], [1, 5, 7, 3], [0, 4, 5, 1], [2, 3, 7, 6], [0, 1, 3, 2], [4, 6, 7, 5]]
)


def _box_quads(lo: Sequence[float], hi: Sequence[float]) -> np.ndarray:
    """(6, 4, 3) faces of the axis-aligned box lo..hi."""
    lo, hi = np.asarray(lo, np.float64), np.asarray(hi, np.float64)
    bits = (np.arange(8)[:, None] >> np.arange(3)) & 1
    return np.where(bits, hi, lo)[_BOX_FACES]


def _ring_quads(r0: float, z0: float, r1: float, z1: float, n: int = 12) -> np.ndarray:
    """(n, 4, 3) side faces of the frustum from radius r0 at z0 to r1 at z1 (about +z)."""
    ang = 2 * np.pi * np.arange(n + 1) / n
    c, s = np.cos(ang), np.sin(ang)
    ring0 = np.stack([r0 * c, r0 * s, np.full(n + 1, z0)], 1)
    ring1 = np.stack([r1 * c, r1 * s, np.full(n + 1, z1)], 1)
    return np.stack([ring0[:-1], ring0[1:], ring1[1:], ring1[:-1]], 1)


def gripper_marker(gripper: GripperDescription, thickness: float = 1.0) -> np.ndarray:
    """(Q, 4, 3) faces of the open gripper's marker in its base frame (see the module docstring).

    Parallel jaw: finger boxes from the inner face outwards (width `MARKER_WIDTH` x opening, at
    most the real finger's), fingertip height and finger base from the description, a crossbar
    under the finger bases and a stem to the origin. `thickness` scales the widths, not the
    positions of the inner faces and tips. Suction: shaft and cup bell out to the lip ring."""
    if gripper.kind == "suction":
        d, r = gripper.depth, gripper.max_opening / 2
        h = gripper.cup.height if gripper.cup is not None else r
        rs = (gripper.cup.shaft_radius if gripper.cup is not None else r / 3) * thickness
        return np.concatenate([_ring_quads(rs, 0.0, rs, d - h), _ring_quads(rs, d - h, r, d)])
    pos, _ = gripper.finger_boxes()
    real = min(pos.hi[0] - pos.lo[0], pos.hi[1] - pos.lo[1])
    w = min(real, MARKER_WIDTH * gripper.max_opening) * thickness
    xi, yc, z0, z1 = pos.lo[0], float(pos.center[1]), pos.lo[2], pos.hi[2]
    b = 0.6 * w  # crossbar and stem thickness
    boxes = [
        ((xi, yc - w / 2, z0), (xi + w, yc + w / 2, z1)),  # +x finger
        ((-xi - w, yc - w / 2, z0), (-xi, yc + w / 2, z1)),  # -x finger
        ((-xi - w, yc - b / 2, z0 - b), (xi + w, yc + b / 2, z0)),  # crossbar
        ((-b / 2, yc - b / 2, 0.0), (b / 2, yc + b / 2, z0 - b)),  # stem
    ]
    return np.concatenate([_box_quads(lo, hi) for lo, hi in boxes])


def gripper_quads(
    gripper: GripperDescription, poses: np.ndarray, thickness: float = 1.0
) -> np.ndarray:
    """(G, Q, 4, 3) marker faces (`gripper_marker`) of each grasp, object frame."""
    return _transform(poses, gripper_marker(gripper, thickness))
