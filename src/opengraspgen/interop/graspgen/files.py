"""One GraspGen grasp JSON: read (checked, path escapes refused) and written."""

from __future__ import annotations

import json
import math
from collections.abc import Iterable
from pathlib import Path

import numpy as np

from opengraspgen.interop.graspgen.format import OFFSET_KEY, GraspGenFormatError, GraspGenObject
from opengraspgen.interop.graspgen.offsets import offset_from_yaml, offset_to_yaml
from opengraspgen.io import atomic_path


def _need(d, key: str, where: str, path: Path):
    if not isinstance(d, dict) or key not in d:
        raise GraspGenFormatError(
            f"{path}: missing key {where + key!r} (not a GraspGen grasp file?)"
        )
    return d[key]


def read_graspgen_object(json_path: str | Path) -> GraspGenObject:
    """Load one GraspGen grasp JSON; errors name the file and the missing or malformed key."""
    p = Path(json_path)
    if not p.is_file():
        raise GraspGenFormatError(f"{p}: GraspGen grasp file not found")
    try:
        raw = json.loads(p.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as e:
        raise GraspGenFormatError(f"{p}: not valid JSON ({e})") from None
    obj = _need(raw, "object", "", p)
    grasps = _need(raw, "grasps", "", p)
    key = _need(obj, "file", "object.", p)
    scale = _need(obj, "scale", "object.", p)
    t_raw = _need(grasps, "transforms", "grasps.", p)
    s_raw = _need(grasps, "object_in_gripper", "grasps.", p)
    if not isinstance(key, str) or not key:
        raise GraspGenFormatError(f"{p}: object.file must be a non-empty string, got {key!r}")
    if (
        isinstance(scale, bool)
        or not isinstance(scale, (int, float))
        or not (math.isfinite(scale) and scale > 0)
    ):
        raise GraspGenFormatError(f"{p}: object.scale must be a positive number, got {scale!r}")
    try:
        transforms = np.asarray(t_raw, dtype=np.float64)
    except (TypeError, ValueError):
        raise GraspGenFormatError(
            f"{p}: grasps.transforms is not an (N,4,4) number array"
        ) from None
    if transforms.size == 0:
        transforms = transforms.reshape(0, 4, 4)
    if transforms.ndim != 3 or transforms.shape[1:] != (4, 4):
        raise GraspGenFormatError(
            f"{p}: grasps.transforms has shape {transforms.shape}, expected (N,4,4)"
        )
    success = np.asarray(s_raw)
    if success.ndim == 2 and success.shape[1] == 1:
        success = success[:, 0]
    if success.size == 0:
        success = success.reshape(0)
    if success.ndim != 1 or len(success) != len(transforms):
        raise GraspGenFormatError(
            f"{p}: grasps.object_in_gripper has shape {success.shape}, expected ({len(transforms)},)"
        )
    if success.dtype != bool:
        if success.dtype.kind not in "iuf" or not np.isin(success, (0, 1)).all():
            raise GraspGenFormatError(f"{p}: grasps.object_in_gripper must be booleans (or 0/1)")
        success = success.astype(bool)
    _check_rigid(transforms, p)
    offset, gripper_name = None, None
    gripper = raw.get("gripper")
    if isinstance(gripper, dict):
        gripper_name = gripper.get("name") if isinstance(gripper.get("name"), str) else None
        if OFFSET_KEY in gripper:
            try:
                offset = offset_from_yaml(gripper[OFFSET_KEY])
            except (ValueError, TypeError) as e:
                raise GraspGenFormatError(f"{p}: gripper.{OFFSET_KEY}: {e}") from None
    return GraspGenObject(str(p), key, key, float(scale), transforms, success, offset, gripper_name)


def _check_rigid(T: np.ndarray, p: Path) -> None:
    if not len(T):
        return
    bad = ~np.isfinite(T).all(axis=(1, 2))
    bad |= ~np.isclose(T[:, 3], [0.0, 0.0, 0.0, 1.0], atol=1e-6).all(axis=1)
    with np.errstate(invalid="ignore"):
        R = T[:, :3, :3]
        err = np.abs(np.einsum("nji,njk->nik", R, R) - np.eye(3)).max(axis=(1, 2))
        bad |= ~(err < 1e-3) | ~(np.linalg.det(R) > 0)
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise GraspGenFormatError(
            f"{p}: grasps.transforms[{i}] is not a rigid transform ({int(bad.sum())} of {len(T)} bad)"
        )


def graspgen_json_text(
    key: str,
    scale: float,
    transforms: np.ndarray,
    success: np.ndarray,
    *,
    gripper_name: str | None = None,
    offset: np.ndarray | None = None,
) -> str:
    """The exact text `write_graspgen_object` writes (sorted keys, compact, repr floats)."""
    transforms = np.asarray(transforms, dtype=np.float64)
    success = np.asarray(success, dtype=bool)
    if (
        transforms.ndim != 3
        or transforms.shape[1:] != (4, 4)
        or success.shape != (len(transforms),)
    ):
        raise ValueError(
            f"transforms must be (N,4,4) and success (N,), got {transforms.shape}, {success.shape}"
        )
    doc = {
        "object": {"file": key, "scale": float(scale)},
        "grasps": {"transforms": transforms.tolist(), "object_in_gripper": success.tolist()},
    }
    if gripper_name is not None or offset is not None:
        g: dict = {} if gripper_name is None else {"name": gripper_name}
        g[OFFSET_KEY] = offset_to_yaml(
            np.eye(4) if offset is None else np.asarray(offset, np.float64)
        )
        doc["gripper"] = g
    # Python's float repr is the shortest string that reads back to the same double: bit-exact.
    return json.dumps(doc, sort_keys=True, separators=(",", ":"), allow_nan=False) + "\n"


def write_graspgen_object(
    json_path: str | Path,
    key: str,
    scale: float,
    transforms: np.ndarray,
    success: np.ndarray,
    *,
    gripper_name: str | None = None,
    offset: np.ndarray | None = None,
) -> Path:
    """Write one GraspGen grasp JSON atomically and deterministically. `key` is object.file (the
    mesh path relative to the object root: GraspGen's only object field besides the scale);
    `transforms` are written as given (asset frame). With `gripper_name` or `offset`, a
    GraspDataGen-style `gripper` block records the asset -> GraspGen offset."""
    path = Path(json_path)
    text = graspgen_json_text(
        key, scale, transforms, success, gripper_name=gripper_name, offset=offset
    )
    with atomic_path(path) as tmp:
        tmp.write_text(text)
    return path


def _write_lines(path: Path, lines: Iterable[str]) -> None:
    with atomic_path(path) as tmp:
        tmp.write_text("".join(f"{s}\n" for s in lines))
