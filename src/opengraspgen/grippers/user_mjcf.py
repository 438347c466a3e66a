"""Bring your own gripper: a MuJoCo MJCF model plus a small description file.

The description YAML has the usual keys (see docs/grippers.md: opening, depth, grasp centre and
the collision boxes the sampler uses) plus an `mjcf:` block naming what in the model is what:

```yaml
mjcf:
  file: franka_emika_panda/hand.xml   # relative to the YAML file; never edited
  base_body: hand                     # the body whose frame is the gripper base
  offset:                             # pose of that frame in ours (+z approach, close along x)
    pos: [0, 0, 0]
    quat: [0.7071068, 0, 0, -0.7071068]   # (w, x, y, z): the Panda's y -> our x
  finger_joints: [finger_joint1, finger_joint2]   # slide joints, one per finger, any order
  actuators: [actuator8]              # one actuator on a fixed tendon over both finger joints,
                                      # or one per finger (joint transmission)
```

`load_user_mjcf` checks everything the shake test relies on, at load, with one-line errors that
name the file and the element (docs/grippers.md, "What is checked at load"): the model compiles;
the base body exists and carries nothing but (at most) a free joint; the two finger joints are
slide joints, limited, on two separate bodies under the base, moving along the gripper x axis
(after `offset`), one finger on each side, with enough travel; no other joint moves in the
gripper (hinges, i.e. linkage grippers, are refused with the reason); the fingers have mass;
the open fingers' inner faces are `max_opening` apart and straddle the TCP (0, 0, depth); every
equality on the gripper is a linear joint coupling of the two fingers that lets them open and
close together, every tendon on it a fixed tendon over the finger joints; the actuators exist and
reach both fingers (directly, through a tendon, or through the coupling). Finally the model is
inserted into an empty shake-test world the way the simulator does (`sim.user_hand`) and compiled,
so renaming or attachment problems surface here and not in the middle of a labelling run.
"""

from __future__ import annotations

import os
from pathlib import Path

import mujoco
import numpy as np

from opengraspgen import se3
from opengraspgen.grippers.description import GripperDescription, GripperError
from opengraspgen.grippers.user_model import UserFinger, UserMjcf, UserTendon, coupled_polycoef

KEYS = ("file", "base_body", "offset", "finger_joints", "actuators")
_REQUIRED = ("file", "base_body", "finger_joints", "actuators")

# mass + armature along each finger slide: with the calibrated protocol a 0.05 g finger still
# closed on a centred box, a 0.01 g one lost it while closing (the built-in Panda's has 15 g)
MIN_FINGER_MASS = 0.001  # kg
# the open fingers' inner faces may differ this much from max_opening (as in the description)
OPENING_TOL = 0.005  # m
# a finger must be able to move at all; one that stops short of the centre is simulated as it is
# (objects thinner than its closed gap are never gripped)
MIN_TRAVEL = 0.001  # m
AXIS_TOL = 0.02  # |cos| of a finger axis against x must be within this of 1 (about 11 degrees)

LINKAGE = (
    "linkage grippers are not supported: the shake test closes two parallel fingers, each on one "
    "slide joint along the gripper x axis, with the simulator's own position actuators; a linkage "
    "(e.g. the Robotiq 2F-85's four-bar, hinge joints closed by equality connects) moves its pads "
    "on an arc, so the TCP depth and the finger boxes the sampler checks change over the stroke, "
    "and its loop joints cannot be driven that way; approximate it with two slide fingers, as the "
    "built-in robotiq_2f_140 does"
)

_JOINT_TYPE = {
    int(mujoco.mjtJoint.mjJNT_FREE): "free",
    int(mujoco.mjtJoint.mjJNT_BALL): "ball",
    int(mujoco.mjtJoint.mjJNT_SLIDE): "slide",
    int(mujoco.mjtJoint.mjJNT_HINGE): "hinge",
}


def _line(msg: object) -> str:
    """One line: MuJoCo's compiler messages span several."""
    return " ".join(str(msg).split())


class _Where:
    """Error messages: YAML keys name the description file, model elements the XML file."""

    def __init__(self, source: str, path: Path | None = None):
        self.source, self.path = source, path

    def key(self, key: str, msg: str) -> GripperError:
        return GripperError(_line(f"{self.source}: mjcf.{key}: {msg}"))

    def el(self, element: str, msg: str, key: str | None = None) -> GripperError:
        return self.at(f"{element}: {msg}", key)

    def at(self, msg: str, key: str | None = None) -> GripperError:
        tail = f" [mjcf.{key} in {self.source}]" if key else ""
        return GripperError(_line(f"{self.path}: {msg}{tail}"))


def _offset(raw: object, where: _Where) -> np.ndarray:
    if raw is None:
        raw = {}
    if not isinstance(raw, dict) or set(raw) - {"pos", "quat"}:
        raise GripperError(
            f"{where.source}: mjcf: offset must be a mapping with pos [x, y, z] and quat [w, x, y, z]"
        )
    try:
        pos = np.asarray(raw.get("pos", [0, 0, 0]), dtype=np.float64)
        quat = np.asarray(raw.get("quat", [1, 0, 0, 0]), dtype=np.float64)
    except (TypeError, ValueError) as e:
        raise GripperError(
            f"{where.source}: mjcf: offset pos [x, y, z] and quat [w, x, y, z] must be numbers ({e})"
        ) from None
    if (
        pos.shape != (3,)
        or quat.shape != (4,)
        or not np.isclose(np.linalg.norm(quat), 1.0, atol=1e-3)
    ):
        raise GripperError(
            f"{where.source}: mjcf: offset needs pos of 3 numbers and a unit quat (w, x, y, z)"
        )
    return se3.pq_to_pose(pos, quat / np.linalg.norm(quat))


def _names(raw: object, key: str, where: _Where, n: tuple[int, ...]) -> tuple[str, ...]:
    names = (
        (raw,) if isinstance(raw, str) else tuple(raw) if isinstance(raw, (list, tuple)) else None
    )
    if names is None or len(names) not in n or not all(isinstance(x, str) and x for x in names):
        want = " or ".join(map(str, n))
        raise where.key(key, f"must be a list of {want} names, got {raw!r}")
    if len(set(names)) != len(names):
        raise where.key(key, f"names must differ, got {list(names)}")
    return names


def _name(model: mujoco.MjModel, obj: mujoco.mjtObj, i: int, kind: str) -> str:
    n = mujoco.mj_id2name(model, obj, i)
    return f"{kind} {n!r}" if n else f"{kind} #{i} (unnamed)"


def _subtree(model: mujoco.MjModel, root: int) -> np.ndarray:
    """(nbody,) bool: the bodies of `root`'s subtree (parents come before children)."""
    keep = np.zeros(model.nbody, bool)
    keep[root] = True
    for b in range(root + 1, model.nbody):
        keep[b] = keep[model.body_parentid[b]]
    return keep


def _colliding(model: mujoco.MjModel, bodies: np.ndarray) -> np.ndarray:
    """Geom ids on `bodies` (bool mask) that take part in collisions."""
    col = (model.geom_contype != 0) | (model.geom_conaffinity != 0)
    return np.flatnonzero(col & bodies[model.geom_bodyid])


def _aabb(
    model: mujoco.MjModel, data: mujoco.MjData, geoms: np.ndarray, T: np.ndarray
) -> np.ndarray:
    """(2, 3) lo/hi of the geoms' bounding boxes in the frame T (T maps world -> that frame)."""
    pts = []
    signs = np.array(np.meshgrid([-1, 1], [-1, 1], [-1, 1])).reshape(3, -1).T
    for g in geoms:
        c, h = model.geom_aabb[g, :3], model.geom_aabb[g, 3:]
        local = c + signs * h
        world = data.geom_xpos[g] + local @ data.geom_xmat[g].reshape(3, 3).T
        pts.append(world @ T[:3, :3].T + T[:3, 3])
    pts = np.concatenate(pts)
    return np.stack([pts.min(0), pts.max(0)])


def _set_fingers(
    model: mujoco.MjModel, data: mujoco.MjData, jids: list[int], qs: list[float]
) -> None:
    mujoco.mj_resetData(model, data)
    for j, q in zip(jids, qs):
        data.qpos[model.jnt_qposadr[j]] = q
    mujoco.mj_kinematics(model, data)


def model_file(desc: GripperDescription) -> Path | None:
    """The MJCF file a description's `mjcf:` block names (relative to the YAML), or None."""
    raw = desc.extra.get("mjcf") if desc.extra else None
    if not isinstance(raw, dict) or "file" not in raw:
        return None
    base_dir = (
        Path(desc.source).parent
        if desc.source and not desc.source.startswith("builtin:")
        else Path(".")
    )
    return (base_dir / str(raw["file"])).resolve()


def load_user_mjcf(desc: GripperDescription) -> UserMjcf:
    """Validate the `mjcf:` block of a description and the model it names (module docstring)."""
    where = _Where(desc.source)
    raw = _check_block(desc)
    path = model_file(desc)
    if not path.is_file():
        raise where.key("file", f"{path} not found")
    where = _Where(desc.source, path)
    try:
        model = mujoco.MjModel.from_xml_path(str(path))
    except ValueError as e:
        raise where.at(f"MuJoCo cannot compile this model: {e}", "file") from None
    T = _offset(raw.get("offset"), where)
    joints = _names(raw["finger_joints"], "finger_joints", where, (2,))
    acts = _names(raw["actuators"], "actuators", where, (1, 2))
    base, sub, jids, fb = _finger_joints(model, raw, joints, where)
    total = _check_masses(model, raw, base, jids, fb, joints, where)
    data, Tw, order, fingers, open_q = _finger_frames(model, T, base, jids, fb, joints, where)
    boxes = _check_open(model, data, desc, Tw, jids, fb, order, fingers, open_q, joints, where)
    # --- equalities, tendons, actuators ------------------------------------------------
    side_of = {f.joint: f for f in fingers}
    coupled = _check_equalities(model, sub, jids, side_of, where)
    tendons = _check_tendons(model, sub, jids, side_of, where)
    _check_actuators(model, acts, jids, joints, tendons, coupled, side_of, where)

    user = UserMjcf(
        file=str(path),
        base_body=str(raw["base_body"]),
        offset=tuple(tuple(float(v) for v in row) for row in T),
        finger_joints=joints,
        actuators=acts,
        fingers=(fingers[0], fingers[1]),
        tendons=tuple(tendons.values()),
        mass=total,
        open_x=(
            (float(boxes[0][0, 0]), float(boxes[0][1, 0])),
            (float(boxes[1][0, 0]), float(boxes[1][1, 0])),
        ),
    )
    _insert(user, desc, where)
    return user


def _check_block(desc: GripperDescription) -> dict:
    """The `mjcf:` mapping, its keys checked, for a parallel-jaw description."""
    raw = desc.extra.get("mjcf")
    if not isinstance(raw, dict):
        raise GripperError(f"{desc.source}: mjcf: must be a mapping with keys {list(KEYS)}")
    if desc.kind != "parallel_jaw":
        raise GripperError(
            f"{desc.source}: mjcf: a user MJCF model is only for kind parallel_jaw, got {desc.kind!r}"
        )
    missing = [k for k in _REQUIRED if k not in raw]
    unknown = sorted(set(raw) - set(KEYS))
    if missing or unknown:
        what = "; ".join(
            f"{w} key(s) {ks}" for w, ks in (("missing", missing), ("unknown", unknown)) if ks
        )
        raise GripperError(
            f"{desc.source}: mjcf: {what} (the keys are {list(KEYS)}, offset optional)"
        )
    return raw


def _finger_joints(model: mujoco.MjModel, raw: dict, joints: tuple, where: _Where):
    """(base body, its subtree mask, the two finger joints' ids, their bodies): the base body
    and the two slide joints under it, checked (no other degree of freedom in the gripper)."""
    J = mujoco.mjtObj.mjOBJ_JOINT
    # --- the base body and the joints under it -------------------------------------------
    base = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, str(raw["base_body"]))
    if base <= 0:
        raise where.at(
            f"no body named {raw['base_body']!r} (the world body cannot be the base)", "base_body"
        )
    sub = _subtree(model, base)
    for j in range(model.body_jntadr[base], model.body_jntadr[base] + model.body_jntnum[base]):
        if model.jnt_type[j] != mujoco.mjtJoint.mjJNT_FREE:
            raise where.el(
                _name(model, J, j, "joint"),
                f"the base body {raw['base_body']!r} has a {_JOINT_TYPE[int(model.jnt_type[j])]} joint; the base is "
                "fixed to the simulator's hand (a free joint on it is ignored), name the body below it",
                "base_body",
            )
    if model.nflex:
        raise where.el(
            "flex", "deformable (flex) elements are not supported in a gripper model", "file"
        )
    jids = []
    for name in joints:
        j = mujoco.mj_name2id(model, J, name)
        if j < 0:
            raise where.at(f"no joint named {name!r}", "finger_joints")
        el = f"joint {name!r}"
        kind = _JOINT_TYPE[int(model.jnt_type[j])]
        if kind in ("hinge", "ball"):
            raise where.at(f"{el} is not a slide joint but a {kind}: {LINKAGE}", "finger_joints")
        if kind != "slide":
            raise where.at(
                f"{el} is not a slide joint but a {kind}; a finger moves on one slide joint",
                "finger_joints",
            )
        if not sub[model.jnt_bodyid[j]] or model.jnt_bodyid[j] == base:
            raise where.el(
                el,
                f"must move a finger body below the base body {raw['base_body']!r}",
                "finger_joints",
            )
        if not model.jnt_limited[j]:
            raise where.el(
                el,
                "has no range: the joint range gives the finger's open and closed ends",
                "finger_joints",
            )
        jids.append(j)
    for j in range(model.njnt):
        if j in jids or not sub[model.jnt_bodyid[j]] or (model.jnt_bodyid[j] == base):
            continue
        kind = _JOINT_TYPE[int(model.jnt_type[j])]
        el = _name(model, J, j, f"{kind} joint")
        if kind in ("hinge", "ball"):
            raise where.el(el, f"moves in the gripper besides the two finger joints: {LINKAGE}")
        raise where.el(
            el,
            "an extra degree of freedom in the gripper besides the two finger joints: the shake "
            "test moves only the two finger slides",
        )
    fb = [int(model.jnt_bodyid[j]) for j in jids]
    if fb[0] == fb[1] or _subtree(model, fb[0])[fb[1]] or _subtree(model, fb[1])[fb[0]]:
        raise where.el(
            f"joints {list(joints)}",
            "must move two separate finger bodies, neither carried by the other",
            "finger_joints",
        )
    return base, sub, jids, fb


def _check_masses(model, raw: dict, base: int, jids: list, fb: list, joints: tuple, where):
    """The gripper's mass (kg): each finger heavy enough along its slide, the base not massless."""
    # --- mass --------------------------------------------------------------------------
    for j, b, name in zip(jids, fb, joints):
        m = float(model.body_subtreemass[b]) + float(model.dof_armature[model.jnt_dofadr[j]])
        if not np.isfinite(m) or m < MIN_FINGER_MASS:
            raise where.el(
                _name(model, mujoco.mjtObj.mjOBJ_BODY, b, "body"),
                f"finger on joint {name!r} has {m:.4g} kg along its slide (mass + armature), below "
                f"{MIN_FINGER_MASS} kg: give it an <inertial> (the simulator's position-controlled fingers "
                "lose objects while closing when this light)",
            )
    fingers_mass = float(sum(model.body_subtreemass[b] for b in fb))
    total = float(model.body_subtreemass[base])
    if total - fingers_mass <= 1e-6:
        raise where.el(
            f"body {raw['base_body']!r}",
            "the gripper's base has no mass: give it an <inertial>",
            "base_body",
        )
    return total


def _finger_frames(model, T: np.ndarray, base: int, jids: list, fb: list, joints: tuple, where):
    """(data, the asset-world -> gripper-frame map, +x finger first order, the fingers, their
    open joint positions): the axes along x, a finger on each side, which end is open."""
    # --- frames: axes along x, a finger on each side, which end is open ----------------
    data = mujoco.MjData(model)
    lo, hi = model.jnt_range[jids, 0], model.jnt_range[jids, 1]
    _set_fingers(model, data, jids, list((lo + hi) / 2))
    base_pose = se3.make_pose(data.xmat[base].reshape(3, 3).copy(), data.xpos[base].copy())
    Tw = T @ se3.invert_pose(base_pose)  # world of the asset -> our gripper frame
    centre, axes = [], []
    for j, b, name in zip(jids, fb, joints):
        geoms = _colliding(model, _subtree(model, b))
        if not len(geoms):
            raise where.el(
                _name(model, mujoco.mjtObj.mjOBJ_BODY, b, "finger body"),
                f"(joint {name!r}) has no colliding geom (contype/conaffinity 0 everywhere)",
            )
        axis = Tw[:3, :3] @ data.xmat[b].reshape(3, 3) @ model.jnt_axis[j]
        if abs(abs(axis[0]) - 1.0) > AXIS_TOL:
            raise where.el(
                f"joint {name!r}",
                f"slides along {np.round(axis, 3).tolist()} in the gripper frame; fingers must close along x "
                "(set mjcf.offset to map the asset's base frame onto ours: +z approach, fingers along x)",
                "offset",
            )
        centre.append(float(_aabb(model, data, geoms, Tw)[:, 0].mean()))
        axes.append(axis)
    if not (centre[0] * centre[1] < 0 and min(abs(c) for c in centre) > 1e-4):
        raise where.el(
            f"joints {list(joints)}",
            f"the fingers' colliding geoms lie at x = {np.round(centre, 4).tolist()} in the gripper frame (mid-range); "
            "need one finger on each side of x = 0 (check mjcf.offset)",
            "offset",
        )
    order = [0, 1] if centre[0] > 0 else [1, 0]  # +x finger first
    fingers, open_q = [], [0.0, 0.0]
    for i, side in zip(order, ("finger_pos", "finger_neg")):
        j = jids[i]
        closing = np.array([-1.0, 0, 0]) if side == "finger_pos" else np.array([1.0, 0, 0])
        sign = 1.0 if float(axes[i] @ closing) > 0 else -1.0
        q_open = float(lo[i] if sign > 0 else hi[i])
        travel = float(hi[i] - lo[i])
        ref = float(model.qpos0[model.jnt_qposadr[j]])
        if travel < MIN_TRAVEL:
            raise where.el(
                f"joint {joints[i]!r}",
                f"range {[float(lo[i]), float(hi[i])]} gives {travel:.4g} m of travel, less than {MIN_TRAVEL} m",
                "finger_joints",
            )
        shift = model.jnt_axis[j] * (q_open - ref)  # body frame
        fingers.append(
            UserFinger(
                side,
                joints[i],
                sign,
                q_open,
                ref,
                float(model.qpos_spring[model.jnt_qposadr[j]]),
                travel,
                tuple(float(v) for v in shift),
            )
        )
        open_q[i] = q_open
    return data, Tw, order, fingers, open_q


def _check_open(model, data, desc, Tw, jids, fb, order, fingers, open_q, joints, where):
    """The open fingers' boxes in the gripper frame, checked against the description's opening
    and depth."""
    # --- the open gripper against the description -------------------------------------
    _set_fingers(model, data, jids, open_q)
    boxes = [_aabb(model, data, _colliding(model, _subtree(model, fb[i])), Tw) for i in order]
    gap = float(boxes[0][0, 0] - boxes[1][1, 0])
    if abs(gap - desc.max_opening) > OPENING_TOL:
        raise where.el(
            f"joints {list(joints)}",
            f"the open fingers' inner faces are {gap:.4f} m apart in the gripper frame, max_opening is "
            f"{desc.max_opening} (within {OPENING_TOL}); check the joint ranges, mjcf.offset and max_opening",
            "offset",
        )
    for box, f in zip(boxes, fingers):
        if not (box[0, 1] < 0 < box[1, 1] and box[0, 2] < desc.depth < box[1, 2]):
            raise where.el(
                f"joint {f.joint!r}",
                f"the open finger spans y {np.round(box[:, 1], 4).tolist()}, z {np.round(box[:, 2], 4).tolist()} in "
                f"the gripper frame: it must straddle the TCP (0, 0, depth = {desc.depth}); check mjcf.offset",
                "offset",
            )
    return boxes


def _involves(model: mujoco.MjModel, objtype: int, i: int, sub: np.ndarray) -> bool:
    """Whether object i (a joint, body, site or tendon) belongs to the gripper's subtree."""
    if i < 0:
        return False
    if objtype == mujoco.mjtObj.mjOBJ_JOINT:
        return bool(sub[model.jnt_bodyid[i]])
    if objtype == mujoco.mjtObj.mjOBJ_BODY:
        return bool(sub[i])
    if objtype == mujoco.mjtObj.mjOBJ_SITE:
        return bool(sub[model.site_bodyid[i]])
    if objtype == mujoco.mjtObj.mjOBJ_GEOM:
        return bool(sub[model.geom_bodyid[i]])
    if objtype == mujoco.mjtObj.mjOBJ_TENDON:
        return any(
            _involves(model, _WRAP_OBJ.get(int(model.wrap_type[w]), -1), model.wrap_objid[w], sub)
            for w in range(model.tendon_adr[i], model.tendon_adr[i] + model.tendon_num[i])
        )
    return True  # anything else: treat as part of the gripper


_WRAP_OBJ = {
    int(mujoco.mjtWrap.mjWRAP_JOINT): mujoco.mjtObj.mjOBJ_JOINT,
    int(mujoco.mjtWrap.mjWRAP_SITE): mujoco.mjtObj.mjOBJ_SITE,
    int(mujoco.mjtWrap.mjWRAP_PULLEY): -1,
    int(mujoco.mjtWrap.mjWRAP_SPHERE): mujoco.mjtObj.mjOBJ_GEOM,
    int(mujoco.mjtWrap.mjWRAP_CYLINDER): mujoco.mjtObj.mjOBJ_GEOM,
}


def _check_equalities(model, sub, jids, side_of, where) -> set[frozenset[int]]:
    """Every equality on the gripper must be a linear coupling of the two finger joints that
    opens and closes them together; returns the coupled joint pairs (active at start)."""
    coupled = set()
    E = mujoco.mjtObj.mjOBJ_EQUALITY
    objtype = getattr(model, "eq_objtype", None)
    for e in range(model.neq):
        t = int(model.eq_type[e])  # an int: numpy ints are not `in` tuples of MuJoCo enums
        o1, o2 = int(model.eq_obj1id[e]), int(model.eq_obj2id[e])
        if t == mujoco.mjtEq.mjEQ_JOINT:
            ot = mujoco.mjtObj.mjOBJ_JOINT
        elif t == mujoco.mjtEq.mjEQ_TENDON:
            ot = mujoco.mjtObj.mjOBJ_TENDON
        elif t in (mujoco.mjtEq.mjEQ_CONNECT, mujoco.mjtEq.mjEQ_WELD):
            ot = int(objtype[e]) if objtype is not None else mujoco.mjtObj.mjOBJ_BODY
        else:
            ot = None
        kind = {
            int(mujoco.mjtEq.mjEQ_JOINT): "joint",
            int(mujoco.mjtEq.mjEQ_TENDON): "tendon",
            int(mujoco.mjtEq.mjEQ_CONNECT): "connect",
            int(mujoco.mjtEq.mjEQ_WELD): "weld",
        }.get(int(t), f"type {int(t)}")
        el = _name(model, E, e, f"equality {kind}")
        if ot is not None and not (_involves(model, ot, o1, sub) or _involves(model, ot, o2, sub)):
            continue  # about elements outside the gripper (an arm): not inserted
        if t in (mujoco.mjtEq.mjEQ_CONNECT, mujoco.mjtEq.mjEQ_WELD):
            raise where.el(el, f"closes a kinematic loop in the gripper: {LINKAGE}")
        if t != mujoco.mjtEq.mjEQ_JOINT:
            raise where.el(
                el,
                "only joint equalities coupling the two finger joints are supported in a gripper",
            )
        if o1 not in jids or (o2 >= 0 and o2 not in jids):
            raise where.el(
                el,
                "couples a finger joint with a joint outside the gripper; only the two finger joints "
                "may be coupled",
            )
        poly = model.eq_data[e, :5]
        if np.any(np.abs(poly[2:]) > 1e-12):
            raise where.el(
                el,
                f"polycoef {poly.tolist()} is not linear; only q1 = c0 + c1 q2 couplings are supported",
            )
        n1 = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_JOINT, o1)
        n2 = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_JOINT, o2) if o2 >= 0 else None
        if n2 is None or o1 == o2:
            raise where.el(
                el, f"locks finger joint {n1!r}; the fingers must be free to open and close"
            )
        c0, c1 = coupled_polycoef(float(poly[0]), float(poly[1]), side_of[n1], side_of[n2])
        if abs(c0) > 1e-4 or abs(c1 - 1.0) > 1e-3:
            raise where.el(
                f"{el} of joints {n1!r}, {n2!r}",
                f"couples the fingers as q1 = {c0:.4g} {c1:+.4g} q2 with each q measured from open towards closed; "
                "the simulator drives both fingers to the same target, so the coupling must be q1 = q2 there "
                "(the fingers open and close together)",
            )
        if model.eq_active0[e]:
            coupled.add(frozenset((o1, o2)))
    return coupled


def _check_tendons(model, sub, jids, side_of, where) -> dict[int, UserTendon]:
    """Tendons on the gripper must be fixed tendons over the finger joints."""
    out = {}
    T = mujoco.mjtObj.mjOBJ_TENDON
    for t in range(model.ntendon):
        if not _involves(model, T, t, sub):
            continue
        ws = range(model.tendon_adr[t], model.tendon_adr[t] + model.tendon_num[t])
        el = _name(model, T, t, "tendon")
        if any(model.wrap_type[w] != mujoco.mjtWrap.mjWRAP_JOINT for w in ws):
            raise where.el(
                el,
                "spatial tendons are not supported in a gripper; only fixed tendons over the finger joints",
            )
        js = [int(model.wrap_objid[w]) for w in ws]
        if any(j not in jids for j in js):
            raise where.el(
                el,
                "spans a joint outside the gripper; a gripper tendon may only span the finger joints",
            )
        names = tuple(mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_JOINT, j) for j in js)
        out[t] = UserTendon(
            index=t,
            name=mujoco.mj_id2name(model, T, t) or "",
            joints=names,
            coefs=tuple(float(model.wrap_prm[w]) for w in ws),
            limited=bool(model.tendon_limited[t]),
            range=(float(model.tendon_range[t, 0]), float(model.tendon_range[t, 1])),
            lengthspring=(
                float(model.tendon_lengthspring[t, 0]),
                float(model.tendon_lengthspring[t, 1]),
            ),
            actfrclimited=bool(model.tendon_actfrclimited[t]),
        )
    return out


def _check_actuators(model, acts, jids, joints, tendons, coupled, side_of, where) -> None:
    """Each listed actuator drives finger joints (directly or through a fixed tendon that moves
    both the same way); together, with the equality couplings, they reach both fingers."""
    reached = set()
    A = mujoco.mjtObj.mjOBJ_ACTUATOR
    for name in acts:
        a = mujoco.mj_name2id(model, A, name)
        el = f"actuator {name!r}"
        if a < 0:
            raise where.at(f"no actuator named {name!r}", "actuators")
        trn, target = model.actuator_trntype[a], int(model.actuator_trnid[a, 0])
        if trn == mujoco.mjtTrn.mjTRN_JOINT:
            if target not in jids:
                raise where.el(
                    el,
                    f"drives {_name(model, mujoco.mjtObj.mjOBJ_JOINT, target, 'joint')}, not one of the "
                    f"finger joints {list(joints)}",
                    "actuators",
                )
            reached.add(target)
        elif trn == mujoco.mjtTrn.mjTRN_TENDON:
            if target not in tendons:
                raise where.el(
                    el,
                    f"drives {_name(model, mujoco.mjtObj.mjOBJ_TENDON, target, 'tendon')}, which does "
                    "not span the finger joints",
                    "actuators",
                )
            ten = tendons[target]
            signs = {}  # per finger joint: how the tendon moves it, + closing
            for n, c in zip(ten.joints, ten.coefs):
                j = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, n)
                signs[j] = signs.get(j, 0.0) + c * side_of[n].sign
            if len({np.sign(v) for v in signs.values() if v != 0}) > 1:
                raise where.el(
                    el,
                    f"its tendon {ten.name!r} closes one finger while it opens the other",
                    "actuators",
                )
            reached |= {j for j, v in signs.items() if v != 0}
        else:
            raise where.el(
                el,
                "transmission must be a finger joint or a fixed tendon over the finger joints",
                "actuators",
            )
    for pair in coupled:  # a coupled finger follows the driven one
        if pair & reached:
            reached |= pair
    missing = [n for j, n in zip(jids, joints) if j not in reached]
    if missing:
        raise where.el(
            f"actuators {list(acts)}",
            f"do not reach finger joint(s) {missing} (neither directly, through a tendon, nor through a joint "
            "equality coupling the fingers): the real gripper could not close that finger",
            "actuators",
        )


_INSERTED: dict[tuple, None] = {}


def _insert(user: UserMjcf, desc: GripperDescription, where: _Where) -> None:
    """Insert the model into an empty shake-test world as the simulator does, compile it and
    check the result (once per model file version)."""
    st = os.stat(user.file)
    key = (user, st.st_mtime_ns, st.st_size)
    if key in _INSERTED:
        return
    from opengraspgen.grippers.user_hand import attach_user_fingers  # the simulator's own insertion

    spec = mujoco.MjSpec()
    spec.compiler.inertiafromgeom = (
        mujoco.mjtInertiaFromGeom.mjINERTIAFROMGEOM_FALSE
    )  # as the shake world
    hand = spec.worldbody.add_body()
    hand.name = "hand"
    hand.add_freejoint()
    hand.mass, hand.inertia = 1e-4, [1e-8] * 3
    try:
        attach_user_fingers(spec, hand, desc, user)
        model = spec.compile()
    except (ValueError, KeyError, AttributeError) as e:
        raise where.at(
            f"cannot be inserted into the shake-test world ({type(e).__name__}: {e})"
        ) from None
    mass = (
        float(model.body_subtreemass[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "hand")])
        - 1e-4
    )
    if abs(mass - user.mass) > 1e-9 + 1e-6 * user.mass:
        raise where.at(
            f"weighs {mass:.6g} kg in the shake-test world but {user.mass:.6g} kg on its own"
        )
    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)
    T = np.eye(4)  # the hand sits at the world origin: world = gripper frame
    for f, x in zip(user.fingers, user.open_x):
        b = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, f.side)
        box = _aabb(model, data, _colliding(model, _subtree(model, b)), T)
        if not np.allclose(box[:, 0], x, atol=1e-6):
            raise where.el(
                f"joint {f.joint!r}",
                f"open finger at x {box[:, 0].tolist()} once inserted, {list(x)} on its own",
            )
    _INSERTED[key] = None
