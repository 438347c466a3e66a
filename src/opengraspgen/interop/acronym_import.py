"""Import ACRONYM grasp files (.h5) as objects + shards, keeping the FleX labels and metrics.

Per .h5 (read with `opengraspgen.interop.acronym.read_acronym`): the mesh it names is found under the
ACRONYM mesh root (`resolve_mesh`), scaled by `object/scale`, repaired like every other object
(duplicate vertices merged, winding fixed), recentred on its bounding box like every object (the
grasps are moved with it, the shift is the record's `origin`) and written as `meshes/<id>.ply` in
metres. The manifest record (source "acronym") takes
density, mass, centre of mass and inertia from the file; volume and extents are the written
mesh's (the objects stage checks the mesh against the recorded volume). One shard per object
holds the file's transforms (shifted into the recentred frame), outcome 0 where `object_in_gripper` else 1 ("dropped
during shake": FleX's boolean does not say how a grasp failed), the four closing/shaking motion
metrics, NaN initial penetration and clearance, source "imported", and metadata
`imported_from` = the .h5 file name. A missing or corrupt .h5, a missing mesh or a mesh path that
leaves the mesh root (absolute, `..`, a symlink out: `acronym.path_escape`) gets a record with
status "rejected" and the reason, and the import goes on. Object ids are
`acronym-<h5 stem>` (the stem carries category, mesh hash and scale, so one mesh at two scales
gives two objects). Splits: `assign_splits(ids, seed, test_fraction)` over the accepted objects.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterable
from pathlib import Path

import numpy as np

from opengraspgen.interop.acronym import read_acronym, resolve_mesh
from opengraspgen.interop.graspgen import (
    MAX_SIZE,
    MIN_SIZE,
    check_outputs_apart,
    empty_record,
    rejection_reason,
    write_object_mesh,
)
from opengraspgen.io import is_environment_error, replace_dir
from opengraspgen.objects.build import OBJECTS_FILES, assign_splits
from opengraspgen.objects.folder import safe_name
from opengraspgen.objects.manifest import ObjectRecord, write_manifest
from opengraspgen.objects.repair import mass_properties, read_mesh, recentre, repair_mesh
from opengraspgen.shards import (
    MOTION_COLUMNS,
    SHARD_FILES,
    ShardMeta,
    make_table,
    shard_name,
    write_shard,
)

SIM_HASH = "imported:acronym"
IMPORTED_FAILURE = 1  # Outcome.DROPPED_DURING_SHAKE


def acronym_object_id(h5_path: str | Path) -> str:
    return "acronym-" + safe_name(Path(h5_path).stem)


def import_acronym(
    h5_paths: Iterable[str | Path],
    mesh_root: str | Path,
    objects_out: str | Path,
    shards_out: str | Path,
    test_fraction: float = 0.2,
    seed: int = 0,
    gripper_name: str = "franka_panda",
) -> list[ObjectRecord]:
    """Import ACRONYM .h5 files (see the module docstring). Both output folders are rewritten.
    Returns the manifest records, sorted by id, ok and rejected."""
    paths = [Path(p) for p in h5_paths]
    if not paths:
        raise ValueError("no ACRONYM .h5 files given")
    if not 0 < test_fraction < 1:
        raise ValueError("test_fraction must be in (0, 1)")
    ids = [acronym_object_id(p) for p in paths]
    dup = sorted({i for i in ids if ids.count(i) > 1})
    if dup:
        raise ValueError(f"two .h5 files give the object id {dup[0]!r}; list each file once")
    check_outputs_apart([*paths, Path(mesh_root)], [Path(objects_out), Path(shards_out)])
    # Both folders are replaced whole at the end, or kept as they were on a failure.
    with (
        replace_dir(objects_out, "import_acronym", OBJECTS_FILES) as objects_stage,
        replace_dir(shards_out, "import_acronym", SHARD_FILES) as shards_stage,
    ):
        records: list[ObjectRecord] = []
        accepted = []
        for oid, path in zip(ids, paths):
            name = Path(path).stem.split("_")[0] or Path(path).stem
            try:
                g = read_acronym(path)
                parts = Path(g.object_file).parts
                name = parts[-2] if len(parts) >= 2 else Path(g.object_file).stem
                mesh, notes = repair_mesh(
                    read_mesh(resolve_mesh(g.object_file, mesh_root, g.path), g.scale),
                    MIN_SIZE,
                    MAX_SIZE,
                )
            except Exception as e:
                if is_environment_error(e):  # a full disk is not a bad object: stop the import
                    raise
                records.append(empty_record(oid, "acronym", name, 0.0, rejection_reason(e)))
                continue
            # ACRONYM's meshes sit metres from their origin: recentre as the objects stage does, and
            # move the file's COM and grasps into that frame (record.origin maps them back).
            mesh, origin = recentre(mesh)
            mp = mass_properties(mesh, g.density)  # volume and extents of the mesh we write
            rel = write_object_mesh(objects_stage, oid, mesh)
            rec = ObjectRecord(
                id=oid,
                source="acronym",
                name=name,
                file=rel,
                scale=g.scale,
                density=g.density,
                mass=g.mass,
                volume=mp.volume,
                com=tuple(float(c - o) for c, o in zip(g.com, origin)),
                inertia=tuple(tuple(float(v) for v in row) for row in g.inertia),
                extents=mp.extents,
                split="",
                status="ok",
                reason="; ".join(notes),
                origin=origin,
            )
            accepted.append((rec, g))
        splits = assign_splits([r.id for r, _ in accepted], seed, test_fraction)
        for rec, g in accepted:
            rec = dataclasses.replace(rec, split=splits[rec.id])
            n = len(g)
            motion = dict(
                zip(
                    MOTION_COLUMNS,
                    (g.closing_linear, g.closing_angular, g.shaking_linear, g.shaking_angular),
                )
            )
            outcome = np.where(g.labels, 0, IMPORTED_FAILURE).astype(np.int8)
            nan = np.full(n, np.nan)
            poses = np.array(g.transforms, dtype=np.float64)
            poses[:, :3, 3] -= np.asarray(rec.origin)
            table = make_table(rec.id, poses, outcome, motion, nan, nan, "imported")
            extra = (
                ("imported_from", Path(g.path).name),
                ("acronym_gripper", g.gripper),
                ("acronym_object_file", g.object_file),
            )
            write_shard(
                shards_stage / shard_name(rec.id),
                table,
                ShardMeta(gripper_name, SIM_HASH, extra=extra),
            )
            records.append(rec)
        write_manifest(objects_stage, records)
    return sorted(records, key=lambda r: r.id)
