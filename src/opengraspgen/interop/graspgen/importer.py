"""A GraspGen dataset folder -> our objects and shards."""

from __future__ import annotations

import dataclasses
import json
import os
from collections import Counter
from collections.abc import Iterable
from pathlib import Path

import numpy as np

from opengraspgen.interop.acronym import path_escape, refused_path
from opengraspgen.interop.graspgen.files import read_graspgen_object
from opengraspgen.interop.graspgen.format import (
    DEFAULT_DENSITY,
    GRASP_DIR,
    IMPORTED_FAILURE,
    MAX_SIZE,
    MIN_SIZE,
    SIM_HASH,
    SPLIT_DIR,
    GraspGenFormatError,
    GraspGenObject,
)
from opengraspgen.interop.graspgen.offsets import apply_offset
from opengraspgen.io import is_environment_error, replace_dir, write_bytes
from opengraspgen.objects.build import MESH_DIR, OBJECTS_FILES, assign_splits, ply_bytes
from opengraspgen.objects.folder import safe_name
from opengraspgen.objects.manifest import ObjectRecord, write_manifest
from opengraspgen.objects.repair import MeshRejected, mass_properties, read_mesh, repair_mesh
from opengraspgen.shards import (
    MOTION_COLUMNS,
    SHARD_FILES,
    ShardMeta,
    make_table,
    shard_name,
    write_shard,
)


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


def empty_record(object_id: str, source: str, name: str, scale: float, reason: str) -> ObjectRecord:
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


def rejection_reason(e: BaseException) -> str:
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


def check_outputs_apart(inputs: Iterable[Path], outputs: Iterable[Path]) -> None:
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
    check_outputs_apart(
        [Path(graspgen_dir), Path(mesh_root)], [Path(objects_out), Path(shards_out)]
    )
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
                records.append(empty_record(oid, "graspgen", f.stem, 1.0, rejection_reason(obj)))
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
        return empty_record(oid, "graspgen", name, obj.scale, rejection_reason(e))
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
