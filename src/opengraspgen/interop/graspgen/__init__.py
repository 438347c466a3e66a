"""Read and write NVIDIA GraspGen's per-object grasp JSON; convert it to and from our shards.

Format (from the official code and docs of github.com/NVlabs/GraspGen: `docs/GRASP_DATASET_FORMAT.md`,
`grasp_gen/dataset/dataset.py` (`load_scenes_from_text_file`, `{root_dir}/{split}.txt`) and
`grasp_gen/dataset/dataset_utils.py` (`GraspJsonDatasetReader`,
`load_object_grasp_datapoint_objaverse`, `load_object_grasp_data`); the writer side from NVIDIA's
GraspDataGen `graspgen` example, which writes the same files):

- one JSON per object::

      {"object": {"file": <key>, "scale": <float>},
       "grasps": {"transforms": [[4x4], ...], "object_in_gripper": [bool, ...]},
       "gripper": {...}}                      # optional; GraspDataGen writes it, GraspGen ignores it

  `object.file` is the object's key: the mesh path relative to the object root (or an Objaverse
  uuid that `<object root>/map_uuid_to_path.json` maps to a path). GraspGen loads that mesh and
  applies `object.scale` to it; the transforms are in the frame of the *scaled* mesh.
- the grasp folder may hold `map_uuid_to_path.json` (object.file -> JSON file name), which
  `GraspJsonDatasetReader` otherwise builds (and writes) on first use;
- split files `train.txt` and `valid.txt`, one key (object.file) per line, blank lines ignored; an
  object may be listed in both. The released dataset on Hugging Face
  (nvidia/PhysicalAI-Robotics-GraspGen) ships the grasps as WebDataset tar shards of the same
  dicts; this module reads and writes the plain JSON folder, the layout GraspGen's JSON reader and
  GraspDataGen use: `<dir>/grasp_data/*.json` (+ `map_uuid_to_path.json`) and
  `<dir>/splits/{train,valid}.txt`. Our "train"/"test" splits map to GraspGen's "train"/"valid".

Frame convention. GraspGen's own convention (`docs/GRIPPER_DESCRIPTION.md`, `grasp_gen/robot.py`)
is ours: origin at the gripper base link, +z approach, fingers closing along x, the TCP at
`depth` along +z (0.10527 m for its Franka, 0.1034 m pad centre for ours: same origin, so no
translation). A JSON's transforms are poses of the gripper *asset's* base link; the loader
right-multiplies each by the gripper's `transform_offset_from_asset_to_graspgen_convention` (from
`config/grippers/<gripper>.yaml`, `[[x, y, z], [qx, qy, qz, qw]]`) to reach that convention:
`ours = json @ offset`, so we write `json = ours @ inv(offset)`. The offset is per gripper and
lives outside the JSON; this module therefore takes it as a parameter, uses the one a JSON
carries in `gripper.transform_offset_from_asset_to_graspgen_convention` (GraspDataGen writes it)
when none is given, and otherwise uses the identity: the ACRONYM-style Franka base frame, which
GraspGen's Franka `GripperModel` (fingers at x = +-0.04 m) and control points also use. Caveat: a
copy of GraspGen's `franka_panda.yaml` found in a fork (not in the official tree we could read)
carries a -90 deg rotation about z ([0, 0, -0.7071, 0.7071]); if the Franka JSONs you import were
written in that asset frame, pass `offset=FRANKA_PANDA_FORK_OFFSET` (CLI: `--gripper-offset
franka_panda`). A quarter turn about the approach axis is unmistakable in the data: the fingers
close along y instead of x. Offsets that are signed axis permutations (identity, quarter turns;
quaternions like 0.7071 are snapped to the exact matrix) are applied by exact column permutation,
so conversions are bit-exact both ways; other offsets go through a float matmul.

What a round trip keeps: shards -> JSON -> shards is bit-exact for the poses (float64 written
with Python's shortest round-tripping repr) and exact for the labels. Everything else collapses:
GraspGen stores one boolean per grasp, so the outcome detail (dropped during the shake, lost while
closing, initial collision, no contact, unstable) is not recoverable, and imported failures get
outcome 1 ("dropped during shake") by convention; motion metrics, initial penetration and
clearance are not in the format (NaN on import); rows not simulated (outcome -1) are not exported.
Our meshes are already in metres with the manifest's scale applied, so exports write
`object.scale = 1.0` with `object.file` = the manifest's mesh path (object root = objects dir).
"""

from __future__ import annotations

from opengraspgen.interop.graspgen.export import shards_to_graspgen
from opengraspgen.interop.graspgen.files import (
    graspgen_json_text,
    read_graspgen_object,
    write_graspgen_object,
)
from opengraspgen.interop.graspgen.format import (
    DEFAULT_DENSITY,
    FRANKA_PANDA_FORK_QUAT_XYZW,
    GRASP_DIR,
    IMPORTED_FAILURE,
    MAX_SIZE,
    MIN_SIZE,
    OFFSET_KEY,
    SIM_HASH,
    SPLIT_DIR,
    SPLIT_FILES,
    UUID_MAP,
    GraspGenFormatError,
    GraspGenObject,
)
from opengraspgen.interop.graspgen.importer import (
    check_outputs_apart,
    empty_record,
    find_graspgen_files,
    graspgen_to_shards,
    read_graspgen_splits,
    rejection_reason,
    resolve_graspgen_mesh,
    write_object_mesh,
)
from opengraspgen.interop.graspgen.offsets import (
    FRANKA_PANDA_FORK_OFFSET,
    NAMED_OFFSETS,
    apply_offset,
    invert_offset,
    offset_from_yaml,
    offset_to_yaml,
    parse_offset,
)

__all__ = [
    "DEFAULT_DENSITY",
    "FRANKA_PANDA_FORK_OFFSET",
    "FRANKA_PANDA_FORK_QUAT_XYZW",
    "GRASP_DIR",
    "IMPORTED_FAILURE",
    "MAX_SIZE",
    "MIN_SIZE",
    "NAMED_OFFSETS",
    "OFFSET_KEY",
    "SIM_HASH",
    "SPLIT_DIR",
    "SPLIT_FILES",
    "UUID_MAP",
    "GraspGenFormatError",
    "GraspGenObject",
    "apply_offset",
    "check_outputs_apart",
    "empty_record",
    "find_graspgen_files",
    "graspgen_json_text",
    "graspgen_to_shards",
    "invert_offset",
    "offset_from_yaml",
    "offset_to_yaml",
    "parse_offset",
    "read_graspgen_object",
    "read_graspgen_splits",
    "rejection_reason",
    "resolve_graspgen_mesh",
    "shards_to_graspgen",
    "write_graspgen_object",
    "write_object_mesh",
]
