"""A user's own MJCF gripper inside the shake-test world.

The validated model (`grippers.user_mjcf`) is attached under the simulator's `hand` body through
its `offset` frame, then normalised to the conventions the trial loop relies on:
- the finger on the +x side becomes body `finger_pos` with joint `finger_pos_slide` (the other
  `finger_neg`), each joint turned so that positive q closes the finger and shifted so that q = 0
  is fully open, range [0, travel];
- finger geoms are named `finger_<side>_u<k>_pad` (the simulator's contact pairs give them the pad
  friction), the rest of the model's colliding geoms become palm geoms;
- the model's own actuators are dropped: the simulator drives both joints with its calibrated
  position actuators (`sim.finger_kp`, `sim.finger_force_limit`), like the built-in grippers.
"""

from __future__ import annotations

import mujoco
import numpy as np

from opengraspgen import se3
from opengraspgen.grippers.description import GripperDescription
from opengraspgen.grippers.user_mjcf import UserMjcf


def _finger_frames(user: UserMjcf) -> dict[str, tuple[float, np.ndarray]]:
    """For each finger joint: x of its body's centre of mass (which side of the gripper the
    finger is on) and the joint axis, both in our gripper frame, at qpos0."""
    model = mujoco.MjModel.from_xml_path(user.file)
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    T = np.array(user.offset)
    base = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, user.base_body)
    base_inv = se3.invert_pose(se3.make_pose(data.xmat[base].reshape(3, 3), data.xpos[base]))
    out = {}
    for name in user.finger_joints:
        j = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, name)
        b = model.jnt_bodyid[j]
        to_ours = T @ base_inv
        com = to_ours[:3, :3] @ data.xipos[b] + to_ours[:3, 3]
        axis = to_ours[:3, :3] @ data.xmat[b].reshape(3, 3) @ model.jnt_axis[j]
        out[name] = (float(com[0]), axis)
    return out


def _subtree(body: mujoco.MjsBody) -> list[mujoco.MjsBody]:
    out, stack = [], [body]
    while stack:
        b = stack.pop()
        out.append(b)
        stack.extend(b.bodies)
    return out


def _ensure_inertia(body: mujoco.MjsBody, mass: float) -> None:
    """The world compiles with inertia-from-geom off; give massless moving bodies a small one."""
    if body.mass <= 0:
        body.mass = mass
        body.inertia = [mass * 1e-4] * 3


def attach_user_fingers(
    spec: mujoco.MjSpec, hand: mujoco.MjsBody, g: GripperDescription, user: UserMjcf
) -> tuple[list[str], list[mujoco.MjsGeom]]:
    """Attach the user's model under `hand`. Returns the finger joint names (+x finger first) and
    the colliding palm geoms (everything outside the finger subtrees)."""
    frames = _finger_frames(user)
    child = mujoco.MjSpec.from_file(user.file)
    for act in list(child.actuators):
        child.delete(act)
    T = np.array(user.offset)
    frame = hand.add_frame(pos=T[:3, 3], quat=se3.mat_to_quat(T[:3, :3]))
    root = frame.attach_body(child.body(user.base_body), "user_", "")
    sides = sorted(user.finger_joints, key=lambda n: -frames[n][0])  # +x finger first
    if frames[sides[0]][0] <= 0 or frames[sides[1]][0] >= 0:
        raise ValueError(f"{user.file}: need one finger on each side of the gripper x axis")
    joints, finger_bodies = [], set()
    for side, name in zip(("finger_pos", "finger_neg"), sides):
        joint = spec.joint(f"user_{name}")
        body = next(b for b in _subtree(root) if any(j.name == joint.name for j in b.joints))
        closing = np.array([-1.0, 0.0, 0.0]) if side == "finger_pos" else np.array([1.0, 0.0, 0.0])
        lo, hi = float(joint.range[0]), float(joint.range[1])
        if float(frames[name][1] @ closing) < 0:  # positive q must close the finger
            joint.axis = -np.asarray(joint.axis)
            lo, hi = -hi, -lo
        # shift the body so q = 0 is the open end of the range (the trial loop starts there)
        R = se3.quat_to_mat(np.asarray(body.quat, dtype=np.float64))
        axis_unit = np.asarray(joint.axis, dtype=np.float64) / np.linalg.norm(joint.axis)
        body.pos = np.asarray(body.pos) + R @ (axis_unit * lo)
        joint.range = [0.0, hi - lo]
        joint.limited = mujoco.mjtLimited.mjLIMITED_TRUE
        body.name, joint.name = side, f"{side}_slide"
        for k, b in enumerate(_subtree(body)):
            finger_bodies.add(b.name)
            _ensure_inertia(b, g.finger_mass)
            for i, geom in enumerate(b.geoms):
                if geom.contype or geom.conaffinity:  # visual-only geoms stay visual
                    geom.name = f"{side}_u{k}_{i}_pad"
        joints.append(joint.name)
    palm = []
    for b in _subtree(root):
        if b.name in finger_bodies:
            continue
        _ensure_inertia(b, 1e-3)
        palm += [geom for geom in b.geoms if geom.contype or geom.conaffinity]
    return joints, palm
