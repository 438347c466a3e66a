"""GraspGen's dataset layout: folder and file names, the split files, the per-object grasp record and its error."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

GRASP_DIR = "grasp_data"
SPLIT_DIR = "splits"
UUID_MAP = "map_uuid_to_path.json"
OFFSET_KEY = "transform_offset_from_asset_to_graspgen_convention"
# Our split -> GraspGen's split file stem.
SPLIT_FILES = {"train": "train", "test": "valid"}
SIM_HASH = "imported:graspgen"
IMPORTED_FAILURE = 1  # Outcome.DROPPED_DURING_SHAKE: the boolean carries no failure mode
DEFAULT_DENSITY = 150.0  # kg/m^3, ACRONYM's and params.yaml's value
MIN_SIZE, MAX_SIZE = 0.005, 2.0  # m, as params.yaml objects.min_size / max_size
# -90 deg about z, from a fork's copy of GraspGen's config/grippers/franka_panda.yaml (see above).
FRANKA_PANDA_FORK_QUAT_XYZW = (0.0, 0.0, -0.7071, 0.7071)


class GraspGenFormatError(ValueError):
    """A GraspGen grasp file or folder is missing or malformed; the message names the file."""


@dataclass(frozen=True)
class GraspGenObject:
    path: str  # the JSON file read
    key: str  # object.file: the key split files list (mesh path relative to the object root, or a uuid)
    mesh_file: (
        str  # the mesh path relative to the object root: object.file (uuids resolve on import)
    )
    scale: float  # object.scale, applied to the mesh file's coordinates
    transforms: (
        np.ndarray
    )  # (N,4,4) float64 as stored: gripper asset base link in the scaled mesh frame
    success: np.ndarray  # (N,) bool, object_in_gripper
    offset: (
        np.ndarray | None
    )  # (4,4) asset -> GraspGen offset the file carries, None if it has none
    gripper_name: str | None  # gripper.name if the file carries one

    def __len__(self) -> int:
        return len(self.success)
