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

import dataclasses
import json
import math
import os
from collections import Counter
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import trimesh.transformations as tra

from opengraspgen.interop.acronym import path_escape, refused_path
from opengraspgen.io import atomic_path, is_environment_error, replace_dir, write_bytes
from opengraspgen.objects.build import MESH_DIR, OBJECTS_FILES, assign_splits, ply_bytes
from opengraspgen.objects.folder import safe_name
from opengraspgen.objects.manifest import ObjectRecord, read_manifest, write_manifest
from opengraspgen.objects.repair import MeshRejected, mass_properties, read_mesh, repair_mesh
from opengraspgen.shards import (
    MOTION_COLUMNS,
    SHARD_FILES,
    ShardMeta,
    list_shards,
    make_table,
    object_id_of,
    poses_of,
    read_shard,
    shard_name,
    write_shard,
)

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


# ----------------------------------------------------------------------------------- offsets


def _signed_permutation(r: np.ndarray) -> bool:
    return bool(
        np.isin(r, (-1.0, 0.0, 1.0)).all()
        and (np.abs(r).sum(axis=0) == 1).all()
        and (np.abs(r).sum(axis=1) == 1).all()
    )


def offset_from_yaml(value) -> np.ndarray:
    """GraspGen's `[[x, y, z], [qx, qy, qz, qw]]` (or a flat 16-list / 4x4) as a 4x4 matrix, as
    `grasp_gen.robot.parse_offset_transform_from_yaml` builds it (quaternion normalised). A
    rotation within 1e-6 of a signed axis permutation is snapped to it exactly."""
    if isinstance(value, (list, tuple)) and len(value) == 2:
        trans, quat = value
        if len(trans) != 3 or len(quat) != 4:
            raise ValueError(f"offset must be [[x, y, z], [qx, qy, qz, qw]], got {value!r}")
        q = [float(v) for v in quat]
        m = tra.quaternion_matrix([q[3], q[0], q[1], q[2]])
        m[:3, 3] = [float(t) for t in trans]
    else:
        m = np.asarray(value, dtype=np.float64).reshape(4, 4)
    R = m[:3, :3]
    if not (
        np.isfinite(m).all()
        and np.allclose(m[3], [0, 0, 0, 1])
        and np.allclose(R.T @ R, np.eye(3), atol=1e-6)
        and np.linalg.det(R) > 0
    ):
        raise ValueError(f"offset {value!r} is not a rigid transform")
    r = np.round(m[:3, :3])
    if _signed_permutation(r) and np.abs(m[:3, :3] - r).max() < 1e-6:
        m[:3, :3] = r + 0.0
    m[3] = [0.0, 0.0, 0.0, 1.0]
    return m


def offset_to_yaml(offset: np.ndarray) -> list[list[float]]:
    """The inverse of `offset_from_yaml`: `[[x, y, z], [qx, qy, qz, qw]]`."""
    w, x, y, z = tra.quaternion_from_matrix(offset)
    if w < 0:
        w, x, y, z = -w, -x, -y, -z
    return [[float(v) + 0.0 for v in offset[:3, 3]], [float(v) + 0.0 for v in (x, y, z, w)]]


FRANKA_PANDA_FORK_OFFSET = offset_from_yaml([[0.0, 0.0, 0.0], list(FRANKA_PANDA_FORK_QUAT_XYZW)])
NAMED_OFFSETS = {"identity": np.eye(4), "franka_panda": FRANKA_PANDA_FORK_OFFSET}


def parse_offset(text: str) -> np.ndarray:
    """CLI form: a name in NAMED_OFFSETS or 'x,y,z,qx,qy,qz,qw'."""
    if text in NAMED_OFFSETS:
        return NAMED_OFFSETS[text].copy()
    try:
        v = [float(s) for s in text.split(",")]
    except ValueError:
        v = []
    if len(v) != 7:
        names = ", ".join(sorted(NAMED_OFFSETS))
        raise ValueError(f"--gripper-offset {text!r}: give one of {names} or x,y,z,qx,qy,qz,qw")
    return offset_from_yaml([v[:3], v[3:]])


def apply_offset(poses: np.ndarray, offset: np.ndarray | None) -> np.ndarray:
    """poses @ offset, (N,4,4). Exact (no rounding, no sign change of zeros) when the offset is a
    signed axis permutation without translation: columns are moved and negated, not summed."""
    poses = np.asarray(poses, dtype=np.float64)
    if offset is None:
        return poses.copy()
    offset = np.asarray(offset, dtype=np.float64)
    rot = offset[:3, :3]
    if _signed_permutation(rot) and not offset[:3, 3].any():
        out = poses.copy()
        for j in range(3):
            k = int(np.flatnonzero(rot[:, j])[0])
            col = poses[:, :3, k]
            out[:, :3, j] = col if rot[k, j] > 0 else -col
        return out
    return poses @ offset


def invert_offset(offset: np.ndarray | None) -> np.ndarray | None:
    if offset is None:
        return None
    offset = np.asarray(offset, dtype=np.float64)
    inv = np.eye(4)
    inv[:3, :3] = offset[:3, :3].T
    inv[:3, 3] = -offset[:3, :3].T @ offset[:3, 3]
    if not offset[:3, 3].any():
        inv[:3, 3] = 0.0
    return inv


# ------------------------------------------------------------------------------ read / write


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


# ---------------------------------------------------------------------------- shards -> JSON


def shards_to_graspgen(
    shards_dir: str | Path,
    objects_dir: str | Path,
    out_dir: str | Path,
    splits: Iterable[str] = ("train", "test"),
    offset: np.ndarray | None = None,
) -> dict:
    """Export every shard as a GraspGen JSON folder (`out_dir` is rewritten whole):
    `out_dir/grasp_data/<object id>.json` + `map_uuid_to_path.json`, and
    `out_dir/splits/{train,valid}.txt` listing the keys (object.file = the manifest's mesh path,
    so GraspGen's object root is `objects_dir`). Only simulated rows (outcome >= 0) are exported;
    objects not in `splits` or with no simulated rows are skipped. `offset` is the target
    gripper's asset -> GraspGen offset (None = identity); the files record it."""
    splits = tuple(splits)
    unknown = sorted(set(splits) - set(SPLIT_FILES))
    if unknown:
        raise ValueError(f"splits: unknown split {unknown[0]!r} (known: {sorted(SPLIT_FILES)})")
    records = {r.id: r for r in read_manifest(objects_dir)}
    paths = list_shards(shards_dir)
    if not paths:
        raise GraspGenFormatError(f"{shards_dir}: no shards to export")
    inv = invert_offset(offset)
    _check_outputs([Path(shards_dir), Path(objects_dir)], [Path(out_dir)])
    # The folder is replaced whole at the end, or kept as it was on a failure.
    with replace_dir(out_dir, "export_graspgen", (f"{GRASP_DIR}/*", f"{SPLIT_DIR}/*.txt")) as out:
        grasp_dir = out / GRASP_DIR
        lists: dict[str, list[str]] = {SPLIT_FILES[s]: [] for s in ("train", "test")}
        uuid_map: dict[str, str] = {}
        n_grasps, skipped = 0, []
        for path in paths:
            table, meta = read_shard(path)
            ids = set(table.column("object_id").to_pylist())
            object_id = next(iter(ids)) if len(ids) == 1 else object_id_of(path)
            if len(ids) > 1:
                raise GraspGenFormatError(f"{path}: shard holds several objects {sorted(ids)}")
            rec = records.get(object_id)
            if rec is None or not rec.ok:
                why = (
                    "not in the manifest"
                    if rec is None
                    else f"rejected in the manifest ({rec.reason})"
                )
                raise GraspGenFormatError(f"{path}: object {object_id!r} is {why}")
            outcome = table.column("outcome").to_numpy()
            keep = outcome >= 0
            if rec.split not in splits or not keep.any():
                skipped.append(object_id)
                continue
            poses = poses_of(table)[keep]
            success = table.column("label").to_numpy(zero_copy_only=False)[keep]
            name = f"{object_id}.json"
            write_graspgen_object(
                grasp_dir / name,
                rec.file,
                1.0,
                apply_offset(poses, inv),
                success,
                gripper_name=meta.gripper,
                offset=offset,
            )
            lists[SPLIT_FILES[rec.split]].append(rec.file)
            uuid_map[rec.file] = name
            n_grasps += int(keep.sum())
        if not uuid_map:
            raise GraspGenFormatError(
                f"{shards_dir}: no simulated grasps of the splits {list(splits)} to export"
            )
        with atomic_path(grasp_dir / UUID_MAP) as tmp:
            tmp.write_text(json.dumps(uuid_map, sort_keys=True, indent=2) + "\n")
        for stem, keys in lists.items():
            _write_lines(out / SPLIT_DIR / f"{stem}.txt", sorted(keys))
    return {
        "objects": len(uuid_map),
        "grasps": n_grasps,
        "train": len(lists["train"]),
        "valid": len(lists["valid"]),
        "skipped": skipped,
    }


# ---------------------------------------------------------------------------- JSON -> shards


def find_graspgen_files(graspgen_dir: str | Path) -> list[Path]:
    """The grasp JSONs of a GraspGen folder: under `grasp_data/` if there is one, else the whole
    folder (recursively, sorted), leaving out uuid maps, split lists and anything under splits/."""
    root = Path(graspgen_dir)
    if not root.is_dir():
        raise GraspGenFormatError(f"{root}: GraspGen folder not found")
    base = root / GRASP_DIR if (root / GRASP_DIR).is_dir() else root
    out = []
    for p in sorted(base.rglob("*.json")):
        rel = p.relative_to(root).parts
        if SPLIT_DIR in rel[:-1] or p.name.startswith(".") or p.name.startswith("map_uuid_to_path"):
            continue
        if p.name.endswith("_scenes.json"):
            continue
        out.append(p)
    return out


def read_graspgen_splits(graspgen_dir: str | Path) -> dict[str, set[str]] | None:
    """{"train": keys, "valid": keys} from the first of `splits/`, `splits/<one folder>/`, the
    folder itself that has `train.txt` / `valid.txt` (or the older `*_scenes.json` lists); None
    when there are none."""
    root = Path(graspgen_dir)
    cands = [root / SPLIT_DIR]
    if (root / SPLIT_DIR).is_dir():
        cands += sorted(p for p in (root / SPLIT_DIR).iterdir() if p.is_dir())
    cands.append(root)
    for d in cands:
        found: dict[str, set[str]] = {}
        for stem in ("train", "valid"):
            txt, js = d / f"{stem}.txt", d / f"{stem}_scenes.json"
            if txt.is_file():
                found[stem] = {s.strip() for s in txt.read_text().splitlines() if s.strip()}
            elif js.is_file():
                try:
                    found[stem] = {str(s) for s in json.loads(js.read_text())}
                except (json.JSONDecodeError, TypeError) as e:
                    raise GraspGenFormatError(f"{js}: not a JSON list of keys ({e})") from None
        if found:
            return {"train": found.get("train", set()), "valid": found.get("valid", set())}
    return None


def resolve_graspgen_mesh(
    key: str, mesh_root: str | Path, source: str | Path | None = None
) -> Path:
    """Where GraspGen finds an object's mesh: `<root>/<key>`, else the key looked up in
    `<root>/map_uuid_to_path_simplified.json` or `<root>/map_uuid_to_path.json`. Both the key
    (from `source`, the grasp JSON) and the map's path (from the map file) must stay inside the
    root (`acronym.path_escape`: not as written, with `..` or an absolute path, nor through a
    symlink); one that leaves it is refused with MeshRejected naming the file it came from."""
    root = Path(mesh_root)
    _refuse_escape(key, root, source)
    direct = root / key
    if direct.is_file():
        _refuse_escape(key, root, source, direct)
        return direct
    tried = [str(direct)]
    for name in ("map_uuid_to_path_simplified.json", "map_uuid_to_path.json"):
        m = root / name
        if m.is_file():
            try:
                mapping = json.loads(m.read_text())
            except json.JSONDecodeError as e:
                raise MeshRejected(f"{m}: not valid JSON ({e})") from None
            if isinstance(mapping, dict) and key in mapping:
                named = str(mapping[key])
                _refuse_escape(named, root, m)
                p = root / named
                if p.is_file():
                    _refuse_escape(named, root, m, p)
                    return p
                tried.append(str(p))
            break
    raise MeshRejected(f"mesh for {key!r} not found under {root} (tried: {', '.join(tried)})")


def _refuse_escape(
    named: str, root: Path, source: str | Path | None, found: Path | None = None
) -> None:
    why = path_escape(named, root, found)
    if why:
        raise MeshRejected(refused_path(source, named, root, why))


def _empty_record(
    object_id: str, source: str, name: str, scale: float, reason: str
) -> ObjectRecord:
    return ObjectRecord(
        id=object_id,
        source=source,
        name=name,
        file="",
        scale=scale,
        density=0.0,
        mass=0.0,
        volume=0.0,
        com=(0.0, 0.0, 0.0),
        inertia=((0.0, 0.0, 0.0),) * 3,
        extents=(0.0, 0.0, 0.0),
        split="",
        status="rejected",
        reason=reason,
    )


def _reason(e: BaseException) -> str:
    if isinstance(e, MeshRejected):
        return e.reason
    first = (str(e).strip().splitlines() or [""])[0]
    return first if isinstance(e, ValueError) else f"unexpected error: {type(e).__name__}: {first}"


def _unique_ids(stems: list[str], prefix: str) -> list[str]:
    ids = [f"{prefix}-{safe_name(s)}" for s in stems]
    seen: Counter[str] = Counter()
    out = []
    for i in ids:
        seen[i] += 1
        out.append(i if seen[i] == 1 else f"{i}-{seen[i]}")
    return out


def _check_outputs(inputs: Iterable[Path], outputs: Iterable[Path]) -> None:
    outs = [Path(o).resolve() for o in outputs]
    if len(set(outs)) != len(outs):
        raise ValueError("the objects and shards output folders must differ")
    for i in inputs:
        ri = Path(i).resolve()
        for o in outs:
            if ri == o or o in ri.parents:
                raise ValueError(f"output folder {o} contains the input {ri}; it would be erased")


def write_object_mesh(objects_out: Path, object_id: str, mesh) -> str:
    rel = f"{MESH_DIR}/{object_id}.ply"
    write_bytes(
        objects_out / rel,
        ply_bytes(np.asarray(mesh.vertices, np.float64), np.asarray(mesh.faces, np.int64)),
    )
    return rel


def graspgen_to_shards(
    graspgen_dir: str | Path,
    mesh_root: str | Path,
    objects_out: str | Path,
    shards_out: str | Path,
    gripper_name: str = "franka_panda",
    test_fraction: float = 0.2,
    seed: int = 0,
    offset: np.ndarray | None = None,
    density: float = DEFAULT_DENSITY,
) -> list[ObjectRecord]:
    """Import a GraspGen JSON folder: each object's mesh (found under `mesh_root` as GraspGen finds
    it) is repaired, scaled by object.scale and written as PLY in metres to `objects_out` with a
    manifest (source "graspgen", mass properties at `density`); its grasps go to one shard in
    `shards_out` (source "imported", outcome 0 = success, 1 = failure, motion / penetration /
    clearance NaN, sim_params_hash "imported:graspgen"). Poses are `json @ offset` (offset: the
    argument, else the file's gripper block, else identity). Splits come from the dataset's
    train/valid lists when present (valid -> "test"; an object in both is "train"; one in
    neither is hashed), else from `assign_splits(seed, test_fraction)`. A bad file or mesh, or a
    mesh path that leaves `mesh_root`, gets a rejected record with the reason and the import goes
    on. Both output folders are rewritten."""
    if not 0 < test_fraction < 1:
        raise ValueError("test_fraction must be in (0, 1)")
    files = find_graspgen_files(graspgen_dir)
    if not files:
        raise GraspGenFormatError(f"{graspgen_dir}: no GraspGen grasp JSON files found")
    _check_outputs([Path(graspgen_dir), Path(mesh_root)], [Path(objects_out), Path(shards_out)])
    split_lists = read_graspgen_splits(graspgen_dir)
    parsed, ids = _parse_all(files)
    # Both folders are replaced whole at the end, or kept as they were on a failure.
    with (
        replace_dir(objects_out, "import_graspgen", OBJECTS_FILES) as objects_stage,
        replace_dir(shards_out, "import_graspgen", SHARD_FILES) as shards_stage,
    ):
        records: list[ObjectRecord] = []
        pending: list[tuple[ObjectRecord, GraspGenObject]] = []
        for oid, obj, f in zip(ids, parsed, files):
            if not isinstance(obj, GraspGenObject):
                records.append(_empty_record(oid, "graspgen", f.stem, 1.0, _reason(obj)))
                continue
            rec = _import_mesh(oid, obj, mesh_root, objects_stage, density)
            if rec.ok:
                pending.append((rec, obj))
            else:
                records.append(rec)
        hashed = assign_splits([r.id for r, _ in pending], seed, test_fraction)
        for rec, obj in pending:
            rec = _with_split(rec, obj, hashed[rec.id], split_lists)
            _write_grasps(
                rec, obj, offset if offset is not None else obj.offset, shards_stage, gripper_name
            )
            records.append(rec)
        write_manifest(objects_stage, records)
    return sorted(records, key=lambda r: r.id)


def _parse_all(files: list[Path]) -> tuple[list[GraspGenObject | BaseException], list[str]]:
    """Each JSON file parsed (or the reason it could not be) and a unique object id for each."""
    parsed: list[GraspGenObject | BaseException] = []
    for f in files:
        try:
            parsed.append(read_graspgen_object(f))
        except GraspGenFormatError as e:
            parsed.append(e)
    stems = [
        os.path.splitext(o.key)[0] if isinstance(o, GraspGenObject) else f.stem
        for o, f in zip(parsed, files)
    ]
    return parsed, _unique_ids(stems, "graspgen")


def _import_mesh(
    oid: str, obj: GraspGenObject, mesh_root: str | Path, objects_out: Path, density: float
) -> ObjectRecord:
    """The object's mesh repaired, scaled and written; its record (split not yet assigned), or a
    rejected record with the reason."""
    name = Path(obj.key).stem or obj.key
    try:
        mesh, notes = repair_mesh(
            read_mesh(resolve_graspgen_mesh(obj.key, mesh_root, obj.path), obj.scale),
            MIN_SIZE,
            MAX_SIZE,
        )
    except Exception as e:
        if is_environment_error(e):  # a full disk is not a bad object: stop the import
            raise
        return _empty_record(oid, "graspgen", name, obj.scale, _reason(e))
    mp = mass_properties(mesh, density)
    rel = write_object_mesh(objects_out, oid, mesh)
    return ObjectRecord(
        id=oid,
        source="graspgen",
        name=name,
        file=rel,
        scale=obj.scale,
        density=density,
        mass=mp.mass,
        volume=mp.volume,
        com=mp.com,
        inertia=mp.inertia,
        extents=mp.extents,
        split="",
        status="ok",
        reason="; ".join(notes),
    )


def _with_split(
    rec: ObjectRecord, obj: GraspGenObject, hashed: str, split_lists: dict[str, set[str]] | None
) -> ObjectRecord:
    """The dataset's own split when its lists name the object (valid -> test), else the hash's."""
    split = hashed
    if split_lists is not None:
        if obj.key in split_lists["train"]:
            split = "train"
        elif obj.key in split_lists["valid"]:
            split = "test"
        else:
            note = "not in the dataset's split files: split by hash"
            rec = dataclasses.replace(rec, reason="; ".join(s for s in (rec.reason, note) if s))
    return dataclasses.replace(rec, split=split)


def _write_grasps(
    rec: ObjectRecord,
    obj: GraspGenObject,
    offset: np.ndarray | None,
    shards_out: Path,
    gripper_name: str,
) -> None:
    """The object's grasps as an "imported" shard (outcome 0 = success, 1 = failure)."""
    poses = apply_offset(obj.transforms, offset)
    nan = np.full(len(poses), np.nan)
    outcome = np.where(obj.success, 0, IMPORTED_FAILURE).astype(np.int8)
    table = make_table(
        rec.id, poses, outcome, {c: nan for c in MOTION_COLUMNS}, nan, nan, "imported"
    )
    extra = (("imported_from", Path(obj.path).name), ("graspgen_key", obj.key))
    write_shard(
        shards_out / shard_name(rec.id), table, ShardMeta(gripper_name, SIM_HASH, extra=extra)
    )
