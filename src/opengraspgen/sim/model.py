"""Build the MuJoCo world of one shake trial from the gripper description and one object.

World = the gripper base frame at t = 0 (docs/design.md §9.1). Bodies:
- `target`: mocap body; the shake is written into its pose.
- `hand`: free body welded to `target` (a mocap body moved directly makes frictionless contacts,
  so objects slip out: docs/design.md §9.3), carrying the palm boxes and two finger bodies on slide joints
  that close along -x (finger_pos) and +x (finger_neg), each driven by a position actuator.
- `object`: free body whose frame is the object mesh frame; its geoms are the convex parts and its
  inertia is given explicitly (from the watertight mesh, never from the overlapping hulls).
The object's pose is not in the model: each trial writes inv(grasp) into its free joint, so one
compiled model serves every grasp of the object.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from opengraspgen.grippers.description import Box, GripperDescription
from opengraspgen.grippers.user_hand import attach_user_fingers
from opengraspgen.grippers.user_mjcf import load_user_mjcf
from opengraspgen.sim.params import SimParams

# contype/conaffinity bits: gripper geoms only collide with object geoms (never with each other).
_GRIPPER_BITS = (1, 2)
_OBJECT_BITS = (2, 1)


@dataclass(frozen=True)
class SimObject:
    """What the simulator needs to know about one object (mesh frame, SI units)."""

    id: str
    parts: list[tuple[np.ndarray, np.ndarray]]  # convex parts: (V (n,3) f8, F (m,3) i4)
    mass: float  # kg
    com: np.ndarray  # (3,) m
    inertia: np.ndarray  # (3,3) kg m^2 about the COM, mesh axes


@dataclass(frozen=True)
class ModelIndex:
    """Ids the trial loop needs, resolved once after compiling."""

    hand_body: int
    object_body: int
    object_qpos: int  # start of the object's free-joint qpos (7)
    object_dof: int  # start of its dofs (6)
    hand_qpos: int
    finger_qpos: tuple[int, int]
    finger_dof: tuple[int, int]
    finger_geoms: tuple[np.ndarray, np.ndarray]  # geom ids of the +x and -x finger
    palm_geoms: np.ndarray
    object_geoms: np.ndarray


def _contact(geom: mujoco.MjsGeom, p: SimParams, bits: tuple[int, int]) -> None:
    geom.contype, geom.conaffinity = bits
    geom.condim = p.condim
    geom.friction = [p.friction, p.torsional_friction(p.friction), 0.0001]
    geom.solref = [p.solref_timeconst, p.solref_dampratio]
    geom.solimp = [p.solimp[0], p.solimp[1], p.solimp[2], 0.5, 2.0]
    geom.margin = p.contact_margin


def _box_geom(body: mujoco.MjsBody, box: Box, p: SimParams, frame_offset: np.ndarray) -> None:
    g = body.add_geom()
    g.name = box.name
    g.type = mujoco.mjtGeom.mjGEOM_BOX
    g.size = box.half_size
    g.pos = box.center - frame_offset
    _contact(g, p, _GRIPPER_BITS)


def _finger_geoms(
    body: mujoco.MjsBody,
    spec: mujoco.MjSpec,
    g: GripperDescription,
    box: Box,
    p: SimParams,
    frame_offset: np.ndarray,
) -> None:
    """One finger as up to three collision geoms along z: the body below the pad (inner face set
    back by `p.finger_recess`), the rubber pad (z in `g.pad_z`, minus `p.pad_edge` at each end),
    and the fingertip band (the last `p.pad_edge` of the finger, its inner tip edge rounded by
    `p.fingertip_radius`). Geoms named `*_pad` get the pad friction, the others the finger's
    (see `_add_finger_pairs`): only the pad is a rubber contact surface on a real hand.

    Real fingertips are rounded, not knife edges: an object touched in the last millimetres of
    the finger meets an inclined surface and is squeezed out along +z instead of being pinched."""
    sign = 1.0 if box.lo[0] > 0 else -1.0  # +1: inner face at box.lo[0]; -1: at box.hi[0]
    inner = box.lo[0] if sign > 0 else box.hi[0]
    outer = box.hi[0] if sign > 0 else box.lo[0]
    z0, z1 = max(g.pad_z[0], box.lo[2]), box.hi[2]
    edge = min(p.pad_edge, (z1 - z0) / 3)
    zb = z0 + edge  # pad from zb to zt; body below zb, tip band above zt
    zt = z1 - edge
    if zb > box.lo[2] + 1e-6:
        lower_inner = inner + sign * min(p.finger_recess, abs(outer - inner) - 1e-3)
        xs = sorted((lower_inner, outer))
        lower = Box(f"{box.name}_base", (xs[0], box.lo[1], box.lo[2]), (xs[1], box.hi[1], zb))
        _box_geom(body, lower, p, frame_offset)
    if edge > 0:
        xs = sorted((inner, outer))
        _box_geom(
            body,
            Box(f"{box.name}_pad", (xs[0], box.lo[1], zb), (xs[1], box.hi[1], zt)),
            p,
            frame_offset,
        )
    top = f"{box.name}_tip" if edge > 0 else f"{box.name}_pad"
    z_lo = zt if edge > 0 else z0
    r = min(p.fingertip_radius, abs(outer - inner), z1 - z_lo)
    a = np.linspace(0.0, np.pi / 2, 7) if r > 0 else np.zeros(1)
    arc_x = inner + sign * r * (1 - np.cos(a))  # from the inner face (z = tip - r) ...
    arc_z = z1 - r + r * np.sin(a)  # ... round to the tip face (x = inner + r)
    pts = []
    for y in (box.lo[1], box.hi[1]):
        pts += [(inner, y, z_lo), (outer, y, z_lo), (outer, y, z1)]
        pts += [(x, y, z) for x, z in zip(arc_x, arc_z)]
    mesh = spec.add_mesh()
    mesh.name = f"{top}_mesh"
    mesh.uservert = (np.asarray(pts) - frame_offset).ravel()  # no faces: MuJoCo takes the hull
    mesh.inertia = mujoco.mjtMeshInertia.mjMESH_INERTIA_SHELL
    geom = body.add_geom()
    geom.name = top
    geom.type = mujoco.mjtGeom.mjGEOM_MESH
    geom.meshname = mesh.name
    _contact(geom, p, _GRIPPER_BITS)


def _add_finger_pairs(spec: mujoco.MjSpec, p: SimParams, n_parts: int) -> None:
    """Finger contacts as explicit pairs, each with its own friction: MuJoCo combines two geoms'
    friction by the max, so the object's mu = 1 would otherwise win over a low-friction finger.
    The finger geoms' own contype/conaffinity are cleared so no second, implicit contact exists."""
    for geom in spec.geoms:
        if not geom.name.startswith("finger_"):
            continue
        geom.contype = geom.conaffinity = 0
        mu = p.friction if geom.name.endswith("_pad") else p.finger_friction
        for k in range(n_parts):
            pair = spec.add_pair()
            pair.geomname1, pair.geomname2 = geom.name, f"part{k}"
            pair.condim = p.condim
            pair.friction = [mu, mu, p.torsional_friction(mu), 0.0001, 0.0001]
            pair.solref = [p.solref_timeconst, p.solref_dampratio]
            pair.solimp = [p.solimp[0], p.solimp[1], p.solimp[2], 0.5, 2.0]
            pair.margin = p.contact_margin


def _box_inertia(mass: float, half: np.ndarray) -> np.ndarray:
    s = (2 * half) ** 2
    return mass / 12.0 * np.array([s[1] + s[2], s[0] + s[2], s[0] + s[1]])


def _set_options(spec: mujoco.MjSpec, p: SimParams) -> None:
    o = spec.option
    o.timestep = p.timestep
    o.gravity = [0.0, 0.0, 0.0]  # the shake replaces gravity (docs/design.md §9.1)
    o.integrator = getattr(mujoco.mjtIntegrator, f"mjINT_{p.integrator.upper()}")
    o.solver = getattr(mujoco.mjtSolver, f"mjSOL_{p.solver.upper()}")
    o.cone = getattr(mujoco.mjtCone, f"mjCONE_{p.cone.upper()}")
    o.impratio = p.impratio
    o.iterations = p.iterations
    o.ls_iterations = p.ls_iterations
    o.tolerance = p.tolerance
    if not p.multiccd:  # MuJoCo 4 runs multi-point convex collisions unless told not to
        o.disableflags |= mujoco.mjtDisableBit.mjDSBL_MULTICCD
    spec.compiler.inertiafromgeom = mujoco.mjtInertiaFromGeom.mjINERTIAFROMGEOM_FALSE


def _add_box_finger(
    spec: mujoco.MjSpec,
    hand: mujoco.MjsBody,
    g: GripperDescription,
    p: SimParams,
    box: Box,
    axis: float,
) -> str:
    """One finger of a described gripper: a body on a slide joint, positive q closing."""
    finger = hand.add_body()
    finger.name = box.name
    finger.pos = [box.center[0], 0.0, g.finger_joint_z]
    finger.mass = g.finger_mass
    finger.ipos = box.center - np.asarray(finger.pos)
    finger.inertia = _box_inertia(g.finger_mass, box.half_size)
    j = finger.add_joint()
    j.name = f"{box.name}_slide"
    j.type = mujoco.mjtJoint.mjJNT_SLIDE
    j.axis = [axis, 0.0, 0.0]  # positive q closes the finger
    j.range = [0.0, g.max_opening / 2]
    j.limited = mujoco.mjtLimited.mjLIMITED_TRUE
    j.damping = [p.finger_damping, 0.0, 0.0]  # MuJoCo 4: linear term first
    # as stiff as the contacts: the default (0.02 s) lets a finger pushed at the force limit
    # overshoot its stop by ~8 mm, which would fake a "closed on nothing"
    j.solref_limit = [p.solref_timeconst, 1.0]
    _finger_geoms(finger, spec, g, box, p, np.asarray(finger.pos))
    return j.name


def _add_hand(spec: mujoco.MjSpec, g: GripperDescription, p: SimParams) -> None:
    target = spec.worldbody.add_body()
    target.name = "target"
    target.mocap = True
    hand = spec.worldbody.add_body()
    hand.name = "hand"
    hand.add_freejoint().name = "hand_free"
    palm_box = g.palm[0]
    hand.mass = g.hand_mass
    hand.ipos = palm_box.center
    hand.inertia = _box_inertia(g.hand_mass, palm_box.half_size)
    if "mjcf" in g.extra:  # a user's MJCF gripper (validated at load), see sim/user_hand.py
        # the attached model carries its own masses: the hand body itself stays (nearly) massless
        hand.mass, hand.inertia = 1e-4, [1e-8] * 3
        joints, palm = attach_user_fingers(spec, hand, g, load_user_mjcf(g))
        for geom in palm:
            _contact(geom, p, _GRIPPER_BITS)
        for name in joints:  # same joint dynamics as the built-in fingers
            spec.joint(name).damping = [p.finger_damping, 0.0, 0.0]
            spec.joint(name).solref_limit = [p.solref_timeconst, 1.0]
    else:
        joints = []
        for box in g.palm:
            _box_geom(hand, box, p, np.zeros(3))
        for box, axis in zip(g.finger_boxes(), (-1.0, 1.0)):
            joints.append(_add_box_finger(spec, hand, g, p, box, axis))
    for name in joints:
        a = spec.add_actuator()
        a.name = name.replace("_slide", "_act")
        a.target = name
        a.trntype = mujoco.mjtTrn.mjTRN_JOINT
        a.set_to_position(kp=p.finger_kp)
        a.forcerange = [-p.finger_force_limit, p.finger_force_limit]
        a.forcelimited = mujoco.mjtLimited.mjLIMITED_TRUE
        a.ctrlrange = [0.0, g.max_opening]
        a.ctrllimited = mujoco.mjtLimited.mjLIMITED_TRUE
    weld = spec.add_equality()
    weld.type = mujoco.mjtEq.mjEQ_WELD
    weld.objtype = mujoco.mjtObj.mjOBJ_BODY
    weld.name1, weld.name2 = "hand", "target"
    # anchor 0, relpose identity, torque scale 1 (docs/design.md §9.3: otherwise the hand rotates freely)
    weld.data = [0, 0, 0, 0, 0, 0, 1, 0, 0, 0, 1, 0]
    weld.solref = [p.weld_timeconst, 1.0]


def _add_object(spec: mujoco.MjSpec, obj: SimObject, p: SimParams) -> None:
    body = spec.worldbody.add_body()
    body.name = "object"
    body.add_freejoint().name = "object_free"
    body.mass = float(obj.mass)
    body.ipos = np.asarray(obj.com, dtype=np.float64)
    I = np.asarray(obj.inertia, dtype=np.float64)
    body.fullinertia = [I[0, 0], I[1, 1], I[2, 2], I[0, 1], I[0, 2], I[1, 2]]
    for k, (V, F) in enumerate(obj.parts):
        mesh = spec.add_mesh()
        mesh.name = f"part{k}"
        mesh.uservert = np.asarray(V, dtype=np.float32).ravel()
        mesh.userface = np.asarray(F, dtype=np.int32).ravel()
        # inertia comes from the body; "shell" keeps thin or tiny hulls from failing to compile
        mesh.inertia = mujoco.mjtMeshInertia.mjMESH_INERTIA_SHELL
        geom = body.add_geom()
        geom.name = f"part{k}"
        geom.type = mujoco.mjtGeom.mjGEOM_MESH
        geom.meshname = mesh.name
        _contact(geom, p, _OBJECT_BITS)


def build_model(
    gripper: GripperDescription, params: SimParams, obj: SimObject
) -> tuple[mujoco.MjModel, ModelIndex]:
    """Compile the trial world once per (gripper, params, object)."""
    if gripper.kind != "parallel_jaw":
        raise ValueError(
            f"{gripper.source}: the shake test needs a parallel-jaw gripper, got {gripper.kind!r}"
        )
    if not obj.parts:
        raise ValueError(f"object {obj.id}: no convex parts to simulate (run the decompose stage)")
    spec = mujoco.MjSpec()
    spec.modelname = f"shake_{obj.id}"
    _set_options(spec, params)
    _add_hand(spec, gripper, params)
    _add_object(spec, obj, params)
    _add_finger_pairs(spec, params, len(obj.parts))
    model = spec.compile()
    return model, _index(model)


def _geoms_of(model: mujoco.MjModel, body: int, exclude: tuple[int, ...] = ()) -> np.ndarray:
    """Geoms of `body` and its descendants, minus the subtrees rooted at `exclude`."""
    keep = np.zeros(model.nbody, bool)
    for b in range(model.nbody):  # parents come before children in MuJoCo's body order
        keep[b] = b not in exclude and (b == body or (b > 0 and keep[model.body_parentid[b]]))
    return np.flatnonzero(keep[model.geom_bodyid]).astype(np.int32)


def _index(model: mujoco.MjModel) -> ModelIndex:
    bid = lambda n: mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, n)
    jid = lambda n: mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, n)
    obj_j = jid("object_free")
    return ModelIndex(
        hand_body=bid("hand"),
        object_body=bid("object"),
        object_qpos=int(model.jnt_qposadr[obj_j]),
        object_dof=int(model.jnt_dofadr[obj_j]),
        hand_qpos=int(model.jnt_qposadr[jid("hand_free")]),
        finger_qpos=(
            int(model.jnt_qposadr[jid("finger_pos_slide")]),
            int(model.jnt_qposadr[jid("finger_neg_slide")]),
        ),
        finger_dof=(
            int(model.jnt_dofadr[jid("finger_pos_slide")]),
            int(model.jnt_dofadr[jid("finger_neg_slide")]),
        ),
        finger_geoms=(_geoms_of(model, bid("finger_pos")), _geoms_of(model, bid("finger_neg"))),
        palm_geoms=_geoms_of(model, bid("hand"), exclude=(bid("finger_pos"), bid("finger_neg"))),
        object_geoms=_geoms_of(model, bid("object")),
    )
