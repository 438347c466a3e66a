"""A user's MuJoCo hand as the loader checked it (`grippers.user_mjcf`) and the simulator inserts it
(`grippers.user_hand`): the parsed fingers, tendons and couplings.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class UserFinger:
    """One finger joint and how it maps onto the simulator's convention (q = 0 fully open,
    positive q closing, range [0, travel]): asset q = open_q + sign * our q."""

    side: str  # "finger_pos" (the +x finger) or "finger_neg"
    joint: str  # the joint's name in the asset
    sign: float  # +1: positive asset q closes the finger; -1: it opens it
    open_q: float  # asset q of the fully open finger
    ref: float  # the asset joint's ref (its qpos0)
    springref: float
    travel: float  # m, range length
    shift: tuple[float, float, float]  # body displacement, body frame, that puts q = 0 at open_q


@dataclass(frozen=True)
class UserTendon:
    """A fixed tendon over the finger joints, as compiled in the asset (file order `index`)."""

    index: int
    name: str
    joints: tuple[str, ...]
    coefs: tuple[float, ...]
    limited: bool
    range: tuple[float, float]
    lengthspring: tuple[float, float]
    actfrclimited: bool


@dataclass(frozen=True)
class UserMjcf:
    """A validated user gripper model and what the simulator needs to insert it."""

    file: str
    base_body: str
    offset: tuple[tuple[float, ...], ...]  # 4x4 pose of the base body's frame in our gripper frame
    finger_joints: tuple[str, str]  # as listed in the description
    actuators: tuple[str, ...]
    fingers: tuple[UserFinger, UserFinger]  # the +x finger first
    tendons: tuple[UserTendon, ...]
    mass: float  # kg, the whole gripper (base subtree) as compiled from the file
    open_x: tuple[
        tuple[float, float], tuple[float, float]
    ]  # x extent of each open finger's colliding geoms


def coupled_polycoef(
    c0: float, c1: float, f1: UserFinger, f2: UserFinger | None
) -> tuple[float, float]:
    """A joint equality q1 - ref1 = c0 + c1 (q2 - ref2) in the asset's joint variables, rewritten
    in the simulator's (q = 0 open, positive closing, ref 0): returns (c0', c1')."""
    a1, s1, r1 = f1.open_q, f1.sign, f1.ref
    if f2 is None:
        return s1 * (c0 - a1 + r1), 0.0
    a2, s2, r2 = f2.open_q, f2.sign, f2.ref
    return s1 * (c0 + c1 * (a2 - r2) - (a1 - r1)), s1 * s2 * c1
