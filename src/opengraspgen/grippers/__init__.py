"""Grippers as data: built-in descriptions (YAML in data/) and user-supplied ones."""

from __future__ import annotations

from dataclasses import dataclass

from opengraspgen.grippers.description import (
    BUILTIN,
    Box,
    GripperDescription,
    GripperError,
    SuctionCup,
    load_description,
)


@dataclass(frozen=True)
class GripperParams:
    """`gripper:` section of params.yaml."""

    name: str  # a built-in name (franka_panda, robotiq_2f_140) or a path to a description YAML

    def load(self) -> GripperDescription:
        """The description; a user gripper's `mjcf:` model is validated here too, so every stage
        fails early with a message naming the file and the key."""
        desc = load_description(self.name)
        if "mjcf" in desc.extra:
            from opengraspgen.grippers.user_mjcf import load_user_mjcf

            load_user_mjcf(desc)
        return desc


__all__ = [
    "BUILTIN",
    "Box",
    "GripperDescription",
    "GripperError",
    "GripperParams",
    "SuctionCup",
    "load_description",
]
