"""Translation normalisation kappa (docs/design.md §10).

kappa = 1 / ( (1/N) sum_i mean_axis( max(t_i) - min(t_i) ) ): for each training object i, the
per-axis extent of its positive grasp translations, averaged over the three axes and then over
objects. Extents are shift-invariant, so the point-cloud-mean frame used by the networks gives the
same value as the mesh frame. GraspGen hand-sets 3.27 for the Franka; we compute it.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from opengraspgen.objects.manifest import read_manifest
from opengraspgen.shards import list_shards, poses_of, read_shard


class KappaError(ValueError):
    pass


@dataclass(frozen=True)
class KappaParams:
    """`kappa:` section of params.yaml."""

    min_positives: int  # objects with fewer positive grasps are left out (their extent is noise)


def kappa_from_translations(per_object: list[np.ndarray]) -> float:
    """per_object: list of (n_i, 3) positive grasp translations."""
    if not per_object:
        raise KappaError("no objects with positive grasps: cannot compute kappa")
    extents = [float(np.mean(t.max(0) - t.min(0))) for t in per_object]
    mean_extent = float(np.mean(extents))
    if mean_extent <= 0:
        raise KappaError("positive grasp translations have zero extent: cannot compute kappa")
    return 1.0 / mean_extent


def compute_kappa(objects_dir: Path, shards_dir: Path, params: KappaParams) -> dict:
    train = {r.id for r in read_manifest(objects_dir) if r.ok and r.split == "train"}
    per_object, used, left_out = [], [], {}
    for path in list_shards(shards_dir):
        table, _ = read_shard(path)
        if table.num_rows == 0:
            continue
        oid = table.column("object_id")[0].as_py()
        if oid not in train:
            continue
        pos = table.filter(table.column("label"))
        if pos.num_rows < params.min_positives:
            left_out[oid] = pos.num_rows
            continue
        per_object.append(poses_of(pos)[:, :3, 3])
        used.append(oid)
    if not per_object and left_out:
        raise KappaError(
            f"{shards_dir}: no training object has kappa.min_positives = {params.min_positives} positive grasps "
            f"(positives per object: {dict(sorted(left_out.items()))}); label more grasps per object "
            "(sampler.n_grasps) or lower kappa.min_positives"
        )
    kappa = kappa_from_translations(per_object)
    return {
        "kappa": round(kappa, 6),
        "n_objects": len(used),
        "n_positives": int(sum(len(t) for t in per_object)),
        "mean_extent_m": round(1.0 / kappa, 6),
        "objects_left_out": dict(sorted(left_out.items())),
    }
