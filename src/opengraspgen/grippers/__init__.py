"""Grippers as data: built-in descriptions (YAML in data/) and user-supplied ones."""

from __future__ import annotations

from dataclasses import dataclass

from opengraspgen.grippers.description import (
    BUILTIN,
    Box,
    GripperDescription,
    GripperError,
    load_description,
)


@dataclass(frozen=True)
class GripperParams:
    """`gripper:` section of params.yaml."""

    name: str  # a built-in name (franka_panda, robotiq_2f_140) or a path to a description YAML

    def load(self) -> GripperDescription:
        return load_description(self.name)


__all__ = ["BUILTIN", "Box", "GripperDescription", "GripperError", "GripperParams", "load_description"]
