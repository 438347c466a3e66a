"""Objects and their labelled grasps, as the learning stages consume them.

`load_objects` joins the objects manifest with one or more shard folders (offline labels,
re-simulated on-generator grasps) into one `ObjectGrasps` per object. Validation objects are carved
from the train split by a hash of the id (`split_validation`), so adding an object never moves
another one between sets.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import trimesh

from opengraspgen.objects.manifest import ObjectRecord, load_object_mesh, read_manifest
from opengraspgen.shards import poses_of, read_shard, shard_name


@dataclass
class ObjectGrasps:
    record: ObjectRecord
    mesh: trimesh.Trimesh
    poses: dict[str, np.ndarray] = field(default_factory=dict)  # source -> (G, 4, 4)
    labels: dict[str, np.ndarray] = field(default_factory=dict)  # source -> (G,) bool

    @property
    def id(self) -> str:
        return self.record.id

    def positives(self, source: str = "offline") -> np.ndarray:
        return (
            self.poses[source][self.labels[source]] if source in self.poses else np.zeros((0, 4, 4))
        )

    def negatives(self, source: str = "offline") -> np.ndarray:
        return (
            self.poses[source][~self.labels[source]]
            if source in self.poses
            else np.zeros((0, 4, 4))
        )


def records_of(objects_dir: str | Path, splits: tuple[str, ...]) -> list[ObjectRecord]:
    return [r for r in read_manifest(objects_dir) if r.ok and r.split in splits]


def load_objects(
    objects_dir: str | Path,
    shard_dirs: dict[str, str | Path],
    splits: tuple[str, ...],
    require: str | None = "offline",
) -> list[ObjectGrasps]:
    """Objects of `splits` (sorted by id) with the grasps of each shard folder, keyed by source
    name. Objects without a shard in the `require` folder are left out (e.g. failed labelling)."""
    out = []
    for rec in records_of(objects_dir, splits):
        paths = {src: Path(d) / shard_name(rec.id) for src, d in shard_dirs.items()}
        if require is not None and not paths[require].is_file():
            continue
        og = ObjectGrasps(rec, load_object_mesh(objects_dir, rec))
        for src, path in paths.items():
            if path.is_file():
                table, _ = read_shard(path)
                og.poses[src] = poses_of(table)
                og.labels[src] = table.column("label").to_numpy(zero_copy_only=False).astype(bool)
        out.append(og)
    return out


def is_validation(object_id: str, fraction: float) -> bool:
    """Deterministic membership of a train-split object in the validation set."""
    h = int.from_bytes(hashlib.sha256(("val:" + object_id).encode()).digest()[:8], "big")
    return h / 2**64 < fraction


def split_validation(
    objects: list[ObjectGrasps], fraction: float
) -> tuple[list[ObjectGrasps], list[ObjectGrasps]]:
    """(training, validation) objects; at least one of each when there are >= 2 objects and
    fraction > 0 (the object with the smallest hash goes to validation if none did)."""
    val = [o for o in objects if is_validation(o.id, fraction)]
    if fraction > 0 and not val and len(objects) >= 2:
        key = lambda o: hashlib.sha256(("val:" + o.id).encode()).digest()
        val = [min(objects, key=key)]
    if len(val) == len(objects) and len(objects) >= 2:
        val = val[:1]
    ids = {o.id for o in val}
    return [o for o in objects if o.id not in ids], val


@dataclass(frozen=True)
class DataParams:
    """`data:` section of params.yaml: where `kappa` and the learning stages read their inputs.

    The defaults are this pipeline's own outputs. To train on imported data (ACRONYM, GraspGen),
    import it (`python -m opengraspgen.interop.cli ...`), decompose the imported objects, and point
    these paths there (docs/interop.md); dvc.yaml interpolates them into the stages."""

    objects: str  # objects folder (manifest + meshes)
    parts: str  # convex parts of those objects (decompose output), for re-simulation
    offline_shards: str  # labelled grasp shards: our `label` output or imported ones
