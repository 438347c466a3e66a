"""A user's own MJCF gripper inside the shake-test world.

The validated model (`grippers.user_mjcf`) is attached under the simulator's `hand` body through
its `offset` frame (the base body's own pose in its file is dropped: `offset` places it), every
name prefixed `user_`, then normalised to the conventions the trial loop relies on:
- the finger on the +x side becomes body `finger_pos` with joint `finger_pos_slide` (the other
  `finger_neg`), each joint turned so that positive q closes the finger and its body shifted so
  that q = 0 is fully open, range [0, travel], ref 0;
- everything in the model that refers to a renamed finger body or joint is rewritten to match:
  contact excludes, fixed tendons (coefficients turned with the joints, lengths shifted with the
  open end) and joint equalities (polycoef rewritten in the new joint variables), so the model's
  own coupling keeps working;
- finger geoms are named `finger_<side>_u<k>_<i>_pad` (the simulator's contact pairs give them the
  pad friction), the rest of the model's colliding geoms become palm geoms;
- masses and inertias are the model's own (each attached element keeps its file's compiler
  settings, so inertia from geoms is computed as in the file);
- the model's actuators, sensors, explicit contact pairs, keyframes, cameras, lights, skins and
  tuples are dropped: the simulator drives both joints with its calibrated position actuators
  (`sim.finger_kp`, `sim.finger_force_limit`), like the built-in grippers, and defines every
  gripper-object contact itself.
"""

from __future__ import annotations

import mujoco
import numpy as np

from opengraspgen import se3
from opengraspgen.grippers.description import GripperDescription
from opengraspgen.grippers.user_model import UserMjcf, coupled_polycoef

PREFIX = "user_"

# tendon attributes copied when a tendon is rebuilt over the renamed joints
_TENDON_ATTRS = (
    "actfrcrange",
    "armature",
    "damping",
    "frictionloss",
    "group",
    "margin",
    "material",
    "rgba",
    "solimp_friction",
    "solimp_limit",
    "solref_friction",
    "solref_limit",
    "springyield",
    "stiffness",
    "userdata",
    "width",
)


def _subtree(body: mujoco.MjsBody, stop: tuple[str, ...] = ()) -> list[mujoco.MjsBody]:
    """The body and its descendants, minus the subtrees of bodies named in `stop`."""
    out, stack = [], [body]
    while stack:
        b = stack.pop()
        out.append(b)
        stack.extend(c for c in b.bodies if c.name not in stop)
    return out


def _colliding(geom: mujoco.MjsGeom) -> bool:
    return bool(geom.contype or geom.conaffinity)


def _orientation(body: mujoco.MjsBody) -> np.ndarray:
    """The body's rotation in its parent (or its frame), however the file wrote it."""
    if body.alt.type == mujoco.mjtOrientation.mjORIENTATION_QUAT:
        q = np.asarray(body.quat, dtype=np.float64)
    else:
        c = body.compiler
        q = np.asarray(
            mujoco.MjSpec.resolve_orientation(
                degree=c.degree, sequence=c.eulerseq, orientation=body.alt
            )
        )
    return se3.quat_to_mat(q / np.linalg.norm(q))


def _strip(child: mujoco.MjSpec, parent: mujoco.MjSpec) -> None:
    """Drop what the shake-test world defines itself, and take the world's options (the child's
    would only be reported as attach conflicts and ignored)."""
    for elements in (
        child.actuators,
        child.sensors,
        child.pairs,
        child.keys,
        child.cameras,
        child.lights,
        child.skins,
        child.tuples,
    ):
        for el in list(elements):
            child.delete(el)
    for name in dir(parent.option):
        if not name.startswith("_"):
            try:
                setattr(child.option, name, getattr(parent.option, name))
            except (AttributeError, TypeError):
                pass


def _normalise_finger(joint: mujoco.MjsJoint, f) -> None:
    """q = 0 fully open, positive closing, range [0, travel], ref 0 (see UserFinger)."""
    body = joint.parent
    body.pos = np.asarray(body.pos, dtype=np.float64) + _orientation(body) @ np.asarray(f.shift)
    if f.sign < 0:
        joint.axis = -np.asarray(joint.axis, dtype=np.float64)
        lo, hi = joint.actfrcrange
        joint.actfrcrange = [-hi, -lo]
    joint.range = [0.0, f.travel]
    joint.limited = mujoco.mjtLimited.mjLIMITED_TRUE
    joint.ref = 0.0
    joint.springref = f.sign * (f.springref - f.open_q)


def attach_user_fingers(
    spec: mujoco.MjSpec, hand: mujoco.MjsBody, g: GripperDescription, user: UserMjcf
) -> tuple[list[str], list[mujoco.MjsGeom]]:
    """Attach the user's model under `hand`. Returns the finger joint names (+x finger first) and
    the colliding palm geoms (everything outside the finger subtrees)."""
    child = mujoco.MjSpec.from_file(user.file)
    _strip(child, spec)
    base = child.body(user.base_body)
    for j in list(base.joints):  # only a free joint can be there (checked at load)
        child.delete(j)
    for f in user.fingers:
        _normalise_finger(child.joint(f.joint), f)
    tendons = list(child.tendons)
    for t in user.tendons:  # unnamed tendons get a name to be found again after attaching
        if not tendons[t.index].name:
            tendons[t.index].name = f"tendon{t.index}"

    T = np.array(user.offset)
    frame = hand.add_frame(pos=T[:3, 3], quat=se3.mat_to_quat(T[:3, :3]))
    root = frame.attach_body(base, PREFIX, "")
    root.pos, root.quat = [0.0, 0.0, 0.0], [1.0, 0.0, 0.0, 0.0]
    root.alt.type = mujoco.mjtOrientation.mjORIENTATION_QUAT

    # rename the fingers, then everything that refers to them
    bodies, joints_map, joints = {}, {}, []
    for f in user.fingers:
        joint = spec.joint(PREFIX + f.joint)
        body = joint.parent
        if body.name:
            bodies[body.name] = f.side
        joints_map[joint.name] = f"{f.side}_slide"
        body.name, joint.name = f.side, f"{f.side}_slide"
        for k, b in enumerate(_subtree(body)):
            for i, geom in enumerate(b.geoms):
                if _colliding(geom):  # visual-only geoms stay visual
                    geom.name = f"{f.side}_u{k}_{i}_pad"
                    geom.gap = 0.0
        joints.append(joint.name)
    for ex in spec.excludes:
        ex.bodyname1 = bodies.get(ex.bodyname1, ex.bodyname1)
        ex.bodyname2 = bodies.get(ex.bodyname2, ex.bodyname2)
    by_side = {f"{PREFIX}{f.joint}": f for f in user.fingers}
    for eq in spec.equalities:
        if eq.type != mujoco.mjtEq.mjEQ_JOINT or eq.name1 not in by_side:
            continue
        data = np.array(eq.data, dtype=np.float64)
        data[0], data[1] = coupled_polycoef(
            data[0], data[1], by_side[eq.name1], by_side.get(eq.name2)
        )
        eq.data = data
        eq.name1, eq.name2 = joints_map[eq.name1], joints_map.get(eq.name2, eq.name2)
    for t in user.tendons:
        _rebuild_tendon(
            spec, spec.tendon(PREFIX + (t.name or f"tendon{t.index}")), t, by_side, joints_map
        )

    palm = []
    for b in _subtree(root, stop=tuple(f.side for f in user.fingers)):
        for geom in b.geoms:
            if _colliding(geom):
                geom.gap = 0.0
                palm.append(geom)
    return joints, palm


def _rebuild_tendon(
    spec: mujoco.MjSpec, old: mujoco.MjsTendon, t, by_side: dict, joints_map: dict
) -> None:
    """A fixed tendon over the renamed finger joints (wraps cannot be edited in place): its
    length L = sum c q in the asset's variables is K + sum (c s) q' in ours, K = sum c open_q."""
    name = old.name
    attrs = {a: getattr(old, a) for a in _TENDON_ATTRS}
    K = 0.0
    wraps = []
    for joint, coef in zip(t.joints, t.coefs):
        f = by_side[PREFIX + joint]
        K += coef * f.open_q
        wraps.append((joints_map[PREFIX + joint], coef * f.sign))
    spec.delete(old)
    new = spec.add_tendon()
    for a, v in attrs.items():
        setattr(new, a, v)
    new.name = name
    for joint, coef in wraps:
        new.wrap_joint(joint, coef)
    new.limited = (
        mujoco.mjtLimited.mjLIMITED_TRUE if t.limited else mujoco.mjtLimited.mjLIMITED_FALSE
    )
    new.actfrclimited = (
        mujoco.mjtLimited.mjLIMITED_TRUE if t.actfrclimited else mujoco.mjtLimited.mjLIMITED_FALSE
    )
    if t.limited:
        new.range = [t.range[0] - K, t.range[1] - K]
    new.springlength = [t.lengthspring[0] - K, t.lengthspring[1] - K]
