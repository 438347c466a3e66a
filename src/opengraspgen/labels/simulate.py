"""Poses to labels: the one path shared by `label`, `resimulate`, `evaluate` and the label checks.

Parallel jaw: the MuJoCo shake test (`opengraspgen.sim`) on the object's convex parts. Suction:
the analytic seal test on the exact mesh (`opengraspgen.labels.suction`).
"""

from __future__ import annotations

import numpy as np
import trimesh

from opengraspgen.grippers import GripperDescription
from opengraspgen.labels.sampler import SampleResult, SamplerParams, sample_antipodal
from opengraspgen.labels.suction import sample_suction, seal_test
from opengraspgen.objects.manifest import ObjectRecord
from opengraspgen.shards import (
    MOTION_COLUMNS,
    make_table,
)
from opengraspgen.sim import ShakeSimulator, SimObject, SimParams


def sample_grasps(
    mesh: trimesh.Trimesh,
    gripper: GripperDescription,
    params: SamplerParams,
    rng: np.random.Generator,
) -> SampleResult:
    """The candidates of the gripper's kind: antipodal pairs for a parallel jaw
    (`opengraspgen.labels.sampler`), approaches along the surface normal for a suction cup
    (`opengraspgen.labels.suction.sample_suction`)."""
    if gripper.kind == "suction":
        return sample_suction(mesh, gripper, params.n_grasps, params.suction_cone_half_angle, rng)
    return sample_antipodal(mesh, gripper, params, rng)


def sim_object(record: ObjectRecord, parts: list[tuple[np.ndarray, np.ndarray]]) -> SimObject:
    return SimObject(
        id=record.id,
        parts=parts,
        mass=record.mass,
        com=np.asarray(record.com, dtype=np.float64),
        inertia=np.asarray(record.inertia, dtype=np.float64),
    )


def simulate_poses(
    record: ObjectRecord,
    parts: list[tuple[np.ndarray, np.ndarray]],
    gripper: GripperDescription,
    sim: SimParams,
    poses: np.ndarray,
    clearance: np.ndarray | None,
    source: str,
    score: np.ndarray | None = None,
    grasp_index: np.ndarray | None = None,
    mesh=None,
):
    """Label given poses of one object -> (shard table, simulator steps). The one path from
    poses to labels, shared by `label`, `resimulate` and `evaluate`.

    Parallel jaw: the MuJoCo shake test on the convex parts; `clearance` is the open-gripper
    clearance to record. Suction: the analytic seal test on the exact `mesh`
    (`opengraspgen.labels.suction`); clearance is the seal test's lip gap, 0 simulator steps."""
    if gripper.kind == "suction":
        if mesh is None:
            raise ValueError("the suction seal test needs the object's mesh")
        seal = seal_test(mesh, gripper, poses)
        nan = np.full(len(poses), np.nan)
        table = make_table(
            record.id,
            poses,
            seal.outcome,
            dict.fromkeys(MOTION_COLUMNS, nan),
            np.where(np.isfinite(seal.delta), np.maximum(0.0, -seal.delta), np.nan),
            seal.delta,
            source=source,
            score=score,
            grasp_index=grasp_index,
        )
        return table, 0
    if clearance is None:
        raise ValueError("the shake test records the open-gripper clearance: pass it")
    batch = ShakeSimulator(gripper, sim, sim_object(record, parts)).run(poses)
    table = make_table(
        record.id,
        poses,
        batch.outcome,
        {
            "object_motion_during_closing_linear": batch.closing_linear,
            "object_motion_during_closing_angular": batch.closing_angular,
            "object_motion_during_shaking_linear": batch.shaking_linear,
            "object_motion_during_shaking_angular": batch.shaking_angular,
        },
        batch.initial_penetration,
        clearance,
        source=source,
        score=score,
        grasp_index=grasp_index,
    )
    return table, int(np.sum(batch.steps))
