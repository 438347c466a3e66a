"""Our shards -> a GraspGen dataset folder (grasp JSONs, splits, uuid map)."""

from __future__ import annotations

import json
from collections.abc import Iterable
from pathlib import Path

import numpy as np

from opengraspgen.interop.graspgen.files import _write_lines, write_graspgen_object
from opengraspgen.interop.graspgen.format import (
    GRASP_DIR,
    SPLIT_DIR,
    SPLIT_FILES,
    UUID_MAP,
    GraspGenFormatError,
)
from opengraspgen.interop.graspgen.importer import check_outputs_apart
from opengraspgen.interop.graspgen.offsets import apply_offset, invert_offset
from opengraspgen.io import atomic_path, replace_dir
from opengraspgen.objects.manifest import read_manifest
from opengraspgen.shards import (
    list_shards,
    object_id_of,
    poses_of,
    read_shard,
)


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
    check_outputs_apart([Path(shards_dir), Path(objects_dir)], [Path(out_dir)])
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
