"""Outcome codes of one simulated grasp trial. Stored as int8 in shards; names in file metadata."""

from __future__ import annotations

import enum


class Outcome(enum.IntEnum):
    HELD = (
        0  # both fingers still touch the object after the shake (suction: the cup seals): label 1
    )
    DROPPED_DURING_SHAKE = 1  # held after closing, lost during the shake
    LOST_DURING_CLOSING = 2  # the object slipped out while the fingers closed
    INITIAL_COLLISION = 3  # the open gripper penetrates the object at t = 0
    NO_CONTACT = 4  # the fingers closed without touching the object
    UNSTABLE = 5  # NaN or exploding simulation
    NO_SEAL = 6  # suction: the cup touches but cannot seal (spring strain, lip over an edge, hole under the cup)

    @property
    def label(self) -> bool:
        return self is Outcome.HELD


OUTCOME_NAMES = {int(o): o.name.lower() for o in Outcome}
