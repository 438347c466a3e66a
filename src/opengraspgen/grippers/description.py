"""A gripper as data: a validated description loaded from YAML.

The description carries what the sampler and the simulator need: opening, TCP depth, where the
antipodal sampler places the contact midpoint, and the collision geometry as boxes in the gripper
base frame (docs/design.md §2, §6). The shake test's MuJoCo model is built from it in
`opengraspgen.sim.model`; an optional `mjcf:` block (kept in `extra`) names the user's own MJCF
model instead, validated by `opengraspgen.grippers.user_mjcf` (docs/grippers.md).
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields
from importlib import resources
from pathlib import Path
from typing import Literal

import numpy as np
import yaml

from opengraspgen.config import load_yaml

BUILTIN = ("franka_panda", "robotiq_2f_140", "suction_30mm")


class GripperError(ValueError):
    """A gripper description is missing, malformed or inconsistent."""


@dataclass(frozen=True)
class Box:
    """Axis-aligned box in the gripper base frame."""

    name: str
    lo: tuple[float, float, float]
    hi: tuple[float, float, float]

    @property
    def center(self) -> np.ndarray:
        return (np.array(self.lo) + np.array(self.hi)) / 2

    @property
    def half_size(self) -> np.ndarray:
        return (np.array(self.hi) - np.array(self.lo)) / 2

    def mirrored_x(self, name: str) -> Box:
        return Box(
            name, (-self.hi[0], self.lo[1], self.lo[2]), (-self.lo[0], self.hi[1], self.hi[2])
        )


@dataclass(frozen=True)
class SuctionCup:
    """A suction cup for the analytic seal test (`opengraspgen.labels.suction`, docs/design.md §6).

    The cup's lip is a ring of `radius` in the plane z = `depth` of the gripper base frame; the
    cup is a hollow cylinder (`wall` thick, `height` tall) on a shaft of `shaft_radius` that
    runs back to the base origin. The seal model is Dex-Net 3.0's spring ring: `ring_vertices`
    vertices on the lip joined by perimeter springs, and flexion springs from each vertex to the
    cup's apex `height` above the lip centre."""

    radius: float  # m, lip ring radius
    wall: float  # m, cup wall thickness outside the ring
    height: float  # m, cup height = the flexion springs' apex above the lip plane
    shaft_radius: float  # m, the shaft from the cup back to the base origin
    ring_vertices: int  # vertices of the spring ring (Dex-Net 3.0: 15)
    spring_tolerance: float  # every spring within this fraction of its rest length (0.1 = +-10 %)
    contact_tolerance: float  # m, the lip may meet the surface this far before/after the pose
    collision_tolerance: (
        float  # m, surface this close in front of the lip is lip contact, not collision
    )


@dataclass(frozen=True)
class ArmLimits:
    """The Cartesian motion envelope of the arm that carries the hand: the shake test may not
    move the hand faster than this (`opengraspgen.sim.envelope`). Default: the Franka Panda's
    Cartesian limits as libfranka publishes them (`franka/rate_limiting.h`)."""

    max_linear_speed: float = 1.7  # m/s
    max_linear_acceleration: float = 13.0  # m/s^2
    max_angular_speed: float = 2.5  # rad/s
    max_angular_acceleration: float = 25.0  # rad/s^2


@dataclass(frozen=True)
class HandRating:
    """What the hand's actuator is rated for, per finger: the simulated grip may not exceed it."""

    max_grip_force: float  # N, continuous force one finger may push with
    max_closing_speed: float  # m/s, fastest a finger closes


@dataclass(frozen=True)
class GripperDescription:
    name: str
    kind: Literal["parallel_jaw", "suction"]  # shake-labelled or analytic
    max_opening: float
    depth: float
    grasp_center: tuple[float, float, float]
    finger_joint_z: float
    hand_mass: float
    finger_mass: float
    palm: tuple[Box, ...]
    finger: Box  # +x finger at full opening
    pad_z: tuple[float, float]
    extra: dict = field(default_factory=dict, compare=False, hash=False)
    source: str = ""
    cup: SuctionCup | None = None  # suction grippers only
    arm: ArmLimits = ArmLimits()  # the arm's Cartesian limits (`arm:` block; default Franka)
    rating: HandRating | None = None  # the hand's actuator rating (`rating:` block), if known

    @property
    def symmetry(self) -> bool | str:
        """Roll symmetry for the evaluation's rotation distances (`metrics.Symmetry`): a round
        suction cup is unchanged by any roll ("axial"), a parallel jaw by a half turn (True)."""
        return "axial" if self.kind == "suction" else True

    @property
    def object_width(self) -> float:
        """Width the `objects` stage sizes procedural objects for and rejects wider objects
        above: `object_width` of the description, else the opening (what a parallel jaw spans)."""
        return float(self.extra.get("object_width", self.max_opening))

    def finger_boxes(self, opening: float | None = None) -> tuple[Box, Box]:
        """(+x finger, -x finger) at the given total opening (default: fully open)."""
        shift = 0.0 if opening is None else (opening - self.max_opening) / 2
        f = self.finger
        right = Box(
            "finger_pos", (f.lo[0] + shift, f.lo[1], f.lo[2]), (f.hi[0] + shift, f.hi[1], f.hi[2])
        )
        return right, right.mirrored_x("finger_neg")

    def open_collision_boxes(self) -> tuple[Box, ...]:
        """Every collision box of the fully open gripper."""
        return self.palm + self.finger_boxes()

    def closing_region(self) -> Box:
        """The volume swept between the open pads: it must contain part of the object."""
        f = self.finger
        return Box(
            "closing_region", (-f.lo[0], f.lo[1], self.pad_z[0]), (f.lo[0], f.hi[1], self.pad_z[1])
        )


def _box(d: dict, where: str, name: str | None = None) -> Box:
    try:
        lo = tuple(float(d[a][0]) for a in "xyz")
        hi = tuple(float(d[a][1]) for a in "xyz")
    except (KeyError, TypeError, IndexError, ValueError) as e:
        raise GripperError(f"{where}: a box needs x, y, z as [min, max] lists ({e!r})") from None
    if any(h <= l for l, h in zip(lo, hi)):
        raise GripperError(f"{where}: box has min >= max on some axis: lo={lo}, hi={hi}")
    return Box(name or str(d.get("name", "box")), lo, hi)


_REQUIRED = ("name", "kind", "max_opening", "depth", "grasp_center")
_PARALLEL_REQUIRED = ("finger_joint_z", "hand_mass", "finger_mass", "palm", "finger", "pad_z")
_NUMBERS = {
    "max_opening": "m",
    "depth": "m",
    "finger_joint_z": "m",
    "hand_mass": "kg",
    "finger_mass": "kg",
    "object_width": "m",
}
_VECTORS = {"grasp_center": 3, "pad_z": 2}


def _is_number(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and np.isfinite(v)


def _check_types(raw: dict, source: str) -> None:
    """Wrong value types as one GripperError naming the file and key (e.g. `max_opening: "7cm"`)."""
    for key, unit in _NUMBERS.items():
        if key in raw and not _is_number(raw[key]):
            raise GripperError(
                f"{source}: {key}: expected a number in {unit} (no unit suffix), got {raw[key]!r}"
            )
    for key, n in _VECTORS.items():
        v = raw.get(key)
        if key in raw and not (
            isinstance(v, list) and len(v) == n and all(_is_number(x) for x in v)
        ):
            raise GripperError(f"{source}: {key}: expected a list of {n} numbers in m, got {v!r}")
    if "palm" in raw and not isinstance(raw["palm"], list):
        raise GripperError(f"{source}: palm: expected a list of boxes, got {raw['palm']!r}")
    if "finger" in raw and not isinstance(raw["finger"], dict):
        raise GripperError(
            f"{source}: finger: expected a box mapping (x, y, z as [min, max]), got {raw['finger']!r}"
        )


def parse_description(raw: dict, source: str) -> GripperDescription:
    """Validate a description dict; errors name the file and the key."""
    if not isinstance(raw, dict):
        raise GripperError(f"{source}: expected a mapping at top level")
    missing = [k for k in _REQUIRED if k not in raw]
    if raw.get("kind") == "parallel_jaw":
        missing += [k for k in _PARALLEL_REQUIRED if k not in raw]
    if missing:
        raise GripperError(f"{source}: missing key(s) {missing}")
    _check_types(raw, source)
    if raw["kind"] not in ("parallel_jaw", "suction"):
        raise GripperError(
            f"{source}: kind must be 'parallel_jaw' or 'suction', got {raw['kind']!r}"
        )
    if not 0 < float(raw["max_opening"]) < 1.0:
        raise GripperError(f"{source}: max_opening {raw['max_opening']} m is not in (0, 1)")
    gc = tuple(float(v) for v in raw["grasp_center"])
    if len(gc) != 3:
        raise GripperError(f"{source}: grasp_center must have 3 numbers")
    known = set(_REQUIRED) | set(_PARALLEL_REQUIRED) | {"arm", "rating"}
    extra = {k: v for k, v in raw.items() if k not in known}
    if "object_width" in raw and not 0 < float(raw["object_width"]) < 1.0:
        raise GripperError(f"{source}: object_width {raw['object_width']} m is not in (0, 1)")
    if raw["kind"] == "suction":
        cup = _cup(raw, source)
        extra.pop("cup")
        dummy = Box("none", (0, 0, 0), (1e-6, 1e-6, 1e-6))
        return GripperDescription(
            str(raw["name"]),
            "suction",
            float(raw["max_opening"]),
            float(raw["depth"]),
            gc,
            0.0,
            0.0,
            0.0,
            (),
            dummy,
            (0.0, 0.0),
            extra,
            source,
            cup,
        )
    palm = tuple(_box(b, f"{source}: palm[{i}]") for i, b in enumerate(raw["palm"]))
    finger = _box(raw["finger"], f"{source}: finger", "finger_pos")
    if finger.lo[0] <= 0:
        raise GripperError(f"{source}: finger must be the +x finger (x min > 0), got {finger.lo}")
    if abs(2 * finger.lo[0] - float(raw["max_opening"])) > 0.005:
        raise GripperError(
            f"{source}: finger inner face at x={finger.lo[0]} does not match max_opening/2="
            f"{float(raw['max_opening']) / 2}"
        )
    pad = tuple(float(v) for v in raw["pad_z"])
    return GripperDescription(
        name=str(raw["name"]),
        kind="parallel_jaw",
        max_opening=float(raw["max_opening"]),
        depth=float(raw["depth"]),
        grasp_center=gc,
        finger_joint_z=float(raw["finger_joint_z"]),
        hand_mass=float(raw["hand_mass"]),
        finger_mass=float(raw["finger_mass"]),
        palm=palm,
        finger=finger,
        pad_z=(pad[0], pad[1]),
        extra=extra,
        source=source,
        arm=_numbers_block(raw, "arm", ArmLimits, source, optional_fields=True) or ArmLimits(),
        rating=_numbers_block(raw, "rating", HandRating, source),
    )


def _numbers_block(raw: dict, key: str, cls: type, source: str, optional_fields: bool = False):
    """A mapping of positive numbers (`arm:`, `rating:`) as `cls`; None when the key is absent.
    `optional_fields`: keys left out keep the dataclass default."""
    if key not in raw:
        return None
    d = raw[key]
    names = [f.name for f in fields(cls)]
    if not isinstance(d, dict):
        raise GripperError(f"{source}: {key}: expected a mapping with keys {names}, got {d!r}")
    unknown = sorted(set(d) - set(names))
    missing = [] if optional_fields else sorted(set(names) - set(d))
    if unknown or missing:
        raise GripperError(
            f"{source}: {key}: unknown key(s) {unknown}, missing key(s) {missing} (keys: {names})"
        )
    for k, v in d.items():
        if not _is_number(v) or v <= 0:
            raise GripperError(f"{source}: {key}.{k}: expected a positive number, got {v!r}")
    return cls(**{k: float(v) for k, v in d.items()})


def _cup(raw: dict, source: str) -> SuctionCup:
    """The `cup:` mapping of a suction description, checked for plausibility."""
    d = raw.get("cup")
    names = [f.name for f in fields(SuctionCup)]
    if not isinstance(d, dict):
        raise GripperError(f"{source}: a suction gripper needs a `cup:` mapping with keys {names}")
    missing, unknown = sorted(set(names) - set(d)), sorted(set(d) - set(names))
    if missing or unknown:
        raise GripperError(f"{source}: cup: missing key(s) {missing}, unknown key(s) {unknown}")
    try:
        cup = SuctionCup(**{k: (int if k == "ring_vertices" else float)(d[k]) for k in names})
    except (TypeError, ValueError) as e:
        raise GripperError(f"{source}: cup: every value must be a number ({e})") from None
    if not 0.001 <= cup.radius <= 0.1:
        raise GripperError(f"{source}: cup.radius {cup.radius} m is not in [0.001, 0.1]")
    if abs(2 * cup.radius - float(raw["max_opening"])) > 1e-6:
        raise GripperError(
            f"{source}: max_opening must be the cup diameter 2 * cup.radius = {2 * cup.radius}"
        )
    if not 0 < cup.height < float(raw["depth"]):
        raise GripperError(
            f"{source}: cup.height {cup.height} m must be in (0, depth = {raw['depth']})"
        )
    if not 0 < cup.shaft_radius <= cup.radius + cup.wall or cup.wall < 0:
        raise GripperError(
            f"{source}: need 0 < cup.shaft_radius <= cup.radius + cup.wall and cup.wall >= 0"
        )
    if cup.ring_vertices < 3:
        raise GripperError(f"{source}: cup.ring_vertices must be >= 3, got {cup.ring_vertices}")
    if not 0 < cup.spring_tolerance < 1:
        raise GripperError(
            f"{source}: cup.spring_tolerance must be a fraction in (0, 1), got {cup.spring_tolerance}"
        )
    if cup.contact_tolerance < 0 or cup.collision_tolerance < 0:
        raise GripperError(
            f"{source}: cup.contact_tolerance and cup.collision_tolerance must be >= 0"
        )
    return cup


def load_description(name_or_path: str | Path) -> GripperDescription:
    """A built-in gripper by name (see BUILTIN) or a user's YAML description file."""
    p = Path(name_or_path)
    if p.suffix in (".yaml", ".yml") or p.exists():
        if not p.exists():
            raise GripperError(f"{p}: gripper description file not found")
        try:
            raw = load_yaml(p.read_text())
        except yaml.YAMLError as e:
            raise GripperError(f"{p}: not valid YAML ({e})") from None
        return parse_description(raw, str(p))
    name = str(name_or_path)
    ref = resources.files("opengraspgen.grippers") / "data" / f"{name}.yaml"
    if not ref.is_file():
        raise GripperError(
            f"unknown gripper {name!r}: use one of {BUILTIN} or a path to a YAML file"
        )
    return parse_description(load_yaml(ref.read_text()), f"builtin:{name}")
