"""Bring your own gripper: a MuJoCo MJCF model plus a small description file.

The description YAML has the usual keys (see docs/grippers.md: opening, depth, grasp centre and
the collision boxes the sampler uses) plus an `mjcf:` block naming what in the model is what:

```yaml
mjcf:
  file: my_gripper.xml        # relative to the YAML file
  base_body: hand             # the body whose frame is the gripper base
  offset:                     # maps the asset's base frame onto ours (+z approach, close along x)
    pos: [0, 0, 0]
    quat: [1, 0, 0, 0]        # (w, x, y, z)
  finger_joints: [left_slide, right_slide]   # slide joints, one per finger
  actuators: [left_act, right_act]           # position actuators driving them
```

`load_user_mjcf` checks, with errors naming the file and the key: the model compiles, the base
body exists, each finger joint exists and is a slide joint whose axis (after the offset) lies
along the gripper x axis, each actuator exists and drives one of the finger joints, and the joint
ranges allow the described opening.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np

from opengraspgen import se3
from opengraspgen.grippers.description import GripperDescription, GripperError


@dataclass(frozen=True)
class UserMjcf:
    """A validated user gripper model and the names the simulator needs."""

    file: str
    base_body: str
    offset: tuple[tuple[float, ...], ...]  # 4x4 pose of the asset base frame in our gripper frame
    finger_joints: tuple[str, str]
    actuators: tuple[str, str]


def _offset(raw: dict, where: str) -> np.ndarray:
    try:
        pos = np.asarray(raw.get("pos", [0, 0, 0]), dtype=np.float64)
        quat = np.asarray(raw.get("quat", [1, 0, 0, 0]), dtype=np.float64)
    except (TypeError, ValueError) as e:
        raise GripperError(f"{where}: offset must have pos [x, y, z] and quat [w, x, y, z] ({e})") from None
    if pos.shape != (3,) or quat.shape != (4,) or not np.isclose(np.linalg.norm(quat), 1.0, atol=1e-3):
        raise GripperError(f"{where}: offset needs pos of 3 numbers and a unit quat (w, x, y, z)")
    return se3.pq_to_pose(pos, quat)


def load_user_mjcf(desc: GripperDescription) -> UserMjcf:
    """Validate the `mjcf:` block of a description and the model it names."""
    where = f"{desc.source}: mjcf"
    raw = desc.extra.get("mjcf")
    if not isinstance(raw, dict):
        raise GripperError(f"{desc.source}: no 'mjcf:' block (file, base_body, finger_joints, actuators)")
    missing = [k for k in ("file", "base_body", "finger_joints", "actuators") if k not in raw]
    if missing:
        raise GripperError(f"{where}: missing key(s) {missing}")
    base_dir = Path(desc.source).parent if desc.source and not desc.source.startswith("builtin:") else Path(".")
    path = (base_dir / str(raw["file"])).resolve()
    if not path.is_file():
        raise GripperError(f"{where}.file: {path} not found")
    try:
        model = mujoco.MjModel.from_xml_path(str(path))
    except ValueError as e:
        raise GripperError(f"{path}: MuJoCo cannot compile this model: {e}") from None
    if mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, str(raw["base_body"])) < 0:
        raise GripperError(f"{where}.base_body: no body named {raw['base_body']!r} in {path.name}")
    joints, acts = tuple(raw["finger_joints"]), tuple(raw["actuators"])
    if len(joints) != 2 or len(acts) != 2:
        raise GripperError(f"{where}: need exactly 2 finger_joints and 2 actuators (parallel jaw)")
    T = _offset(raw.get("offset", {}), where)
    jids = []
    for name in joints:
        j = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, name)
        if j < 0:
            raise GripperError(f"{where}.finger_joints: no joint named {name!r} in {path.name}")
        if model.jnt_type[j] != mujoco.mjtJoint.mjJNT_SLIDE:
            raise GripperError(f"{where}.finger_joints: {name!r} is not a slide joint (parallel jaws need slides)")
        jids.append(j)
    _check_axes(model, jids, joints, T, where)
    for name in acts:
        a = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_ACTUATOR, name)
        if a < 0:
            raise GripperError(f"{where}.actuators: no actuator named {name!r} in {path.name}")
        if model.actuator_trntype[a] != mujoco.mjtTrn.mjTRN_JOINT or model.actuator_trnid[a, 0] not in jids:
            raise GripperError(f"{where}.actuators: {name!r} does not drive one of the finger joints {joints}")
    travel = sum(float(model.jnt_range[j, 1] - model.jnt_range[j, 0]) for j in jids)
    if model.jnt_limited[jids].all() and travel + 1e-4 < desc.max_opening:
        raise GripperError(
            f"{where}: finger joint ranges allow {travel:.4f} m of travel, less than max_opening {desc.max_opening}"
        )
    return UserMjcf(str(path), str(raw["base_body"]), tuple(map(tuple, T)), joints, acts)


def _check_axes(model: mujoco.MjModel, jids: list[int], names: tuple, T: np.ndarray, where: str) -> None:
    """Finger joint axes, expressed in our gripper frame, must lie along x."""
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    for j, name in zip(jids, names):
        body = model.jnt_bodyid[j]
        axis_world = data.xmat[body].reshape(3, 3) @ model.jnt_axis[j]
        axis = T[:3, :3] @ axis_world  # asset base assumed at the asset's world origin
        if abs(abs(axis[0]) - 1.0) > 0.02:
            raise GripperError(
                f"{where}.finger_joints: {name!r} slides along {np.round(axis, 3).tolist()} in the gripper "
                "frame; fingers must close along x (fix `offset` to map the asset's frame onto ours)"
            )
