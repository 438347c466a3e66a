"""Label generated grasps with the labelling simulator: the `resimulate` stage, also used by
`evaluate` (docs/design.md §13, §14).

Input: a folder of shards of not-yet-simulated grasps (outcome -1, e.g. from
`sample_on_generator`). Output: one shard per object with the same poses, grasp indices, source
and scores, now labelled by the same `ShakeSimulator` code path and parameters as the offline
labels (`label.simulate_poses`). Colliding grasps come out as `initial collision` (negatives).
Before anything runs, the simulator-parameter hash is compared with the offline labels' hash
(from their shard metadata) and a mismatch is an error: on-generator and offline labels must come
from one simulator.

Resumable like `label`: each output shard carries a key hashing its input shard and the
simulator; finished ones are kept on a rerun.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from opengraspgen.config import stable_hash
from opengraspgen.executors import run_shard_tasks
from opengraspgen.grippers import GripperDescription
from opengraspgen.grippers.geometry import MeshGeometry
from opengraspgen.io import OWNER_FILE, claim_dir, file_sha256, is_environment_error
from opengraspgen.labels.simulate import simulate_poses
from opengraspgen.objects.manifest import ObjectRecord, load_object_mesh, read_manifest
from opengraspgen.parts.format import load_parts
from opengraspgen.provenance import LABEL_LIBRARIES, code_digest, library_versions
from opengraspgen.shards import (
    SHARD_FILES,
    ShardError,
    ShardMeta,
    list_shards,
    object_id_of,
    poses_of,
    read_shard,
    read_shard_meta,
    write_shard,
)
from opengraspgen.sim import SimParams, sim_params_hash


class SimulatorMismatch(ValueError):
    """The simulator parameters differ from those of the offline labels."""


@dataclass(frozen=True)
class ResimTask:
    record: ObjectRecord
    in_path: str
    out_path: str
    objects_dir: str
    parts_dir: str
    gripper: GripperDescription
    sim: SimParams
    spacing: float
    meta: ShardMeta


@dataclass(frozen=True)
class ResimResult:
    object_id: str
    n: int
    steps: int
    seconds: float
    error: str = ""


def offline_sim_hash(offline_dir: Path) -> str:
    """The one simulator hash of the offline label shards (error if they disagree)."""
    hashes = {read_shard_meta(p).sim_params_hash for p in list_shards(offline_dir)}
    if len(hashes) != 1:
        raise SimulatorMismatch(
            f"{offline_dir}: shards carry {len(hashes)} simulator hashes {sorted(hashes)}"
        )
    return hashes.pop()


def check_same_simulator(gripper: GripperDescription, sim: SimParams, offline_dir: Path) -> str:
    """Our simulator hash; raises if the offline labels came from other simulator parameters.
    Imported labels (hash `imported:...`, from ACRONYM's FleX or GraspGen's Isaac) have no hash of
    ours to compare with: they pass, and the caller records that."""
    ours = sim_params_hash(gripper, sim)
    theirs = offline_sim_hash(offline_dir)
    if theirs.startswith("imported:"):
        return theirs
    if ours != theirs:
        raise SimulatorMismatch(
            f"simulator parameters (hash {ours}) differ from those of the offline labels in {offline_dir} "
            f"(hash {theirs}): re-run `label` with the current sim params, or restore them"
        )
    return ours


def resimulate_object(task: ResimTask) -> ResimResult:
    t0 = time.perf_counter()
    rec = task.record
    try:
        table, _ = read_shard(task.in_path)
        poses = poses_of(table)
        mesh = load_object_mesh(task.objects_dir, rec)
        if task.gripper.kind == "suction":
            clearance = None  # the seal test measures the lip gap itself
        else:
            clearance = (
                MeshGeometry(mesh, task.spacing).clearance(poses, task.gripper)
                if len(poses)
                else np.zeros(0)
            )
        parts = load_parts(task.parts_dir, rec.id)
        score = table.column("score").to_numpy(zero_copy_only=False)
        out, steps = simulate_poses(
            rec,
            parts,
            task.gripper,
            task.sim,
            poses,
            clearance,
            source=table.column("source")[0].as_py() if len(table) else "on_generator",
            score=None if table.column("score").null_count == len(table) else score,
            grasp_index=table.column("grasp_index").to_numpy(),
            mesh=mesh,
        )
        write_shard(task.out_path, out, task.meta)
        return ResimResult(rec.id, len(poses), steps, time.perf_counter() - t0)
    except Exception as e:
        if is_environment_error(e):  # a full disk is not a bad object: stop the run
            raise
        return ResimResult(rec.id, 0, 0, time.perf_counter() - t0, f"{type(e).__name__}: {e}")


def plan(
    in_dir: Path,
    out_dir: Path,
    objects_dir: Path,
    parts_dir: Path,
    gripper: GripperDescription,
    sim: SimParams,
    spacing: float,
) -> tuple[list[ResimTask], list[str]]:
    simhash = sim_params_hash(gripper, sim)
    claim_dir(out_dir, "resimulate", SHARD_FILES)  # a foreign file stops the run, untouched
    records = {r.id: r for r in read_manifest(objects_dir) if r.ok}
    tasks, done, keep = [], [], set()
    for path in list_shards(in_dir):
        oid = object_id_of(path)
        if oid not in records:
            raise ShardError(f"{path}: object {oid!r} is not in the objects manifest {objects_dir}")
        key = stable_hash(
            {
                "in": file_sha256(path),
                "sim": simhash,
                "spacing": spacing,
                "code": code_digest(resimulate_object),
                "libraries": library_versions(LABEL_LIBRARIES),
            }
        )
        out = out_dir / path.name
        keep.add(out.name)
        src_meta = read_shard_meta(path)
        meta = ShardMeta(
            gripper.name,
            simhash,
            extra=(*[kv for kv in src_meta.extra if kv[0] != "resume_key"], ("resume_key", key)),
        )
        if out.exists():
            try:
                if read_shard_meta(out).get("resume_key") == key:
                    read_shard(out)  # rows checked too: a damaged shard is resimulated
                    done.append(oid)
                    continue
            except ShardError:
                pass
        tasks.append(
            ResimTask(
                records[oid],
                str(path),
                str(out),
                str(objects_dir),
                str(parts_dir),
                gripper,
                sim,
                spacing,
                meta,
            )
        )
    redo = {Path(t.out_path).name for t in tasks}
    for p in sorted(out_dir.iterdir()):
        if p.name != OWNER_FILE and (p.name not in keep or p.name in redo):
            p.unlink()
    return tasks, done


def run_resimulate(
    *,
    in_dir: Path,
    out_dir: Path,
    objects_dir: Path,
    parts_dir: Path,
    offline_dir: Path | None,
    gripper: GripperDescription,
    sim: SimParams,
    spacing: float,
    workers: int,
    progress: bool = True,
    desc: str = "resimulate",
) -> tuple[dict, dict]:
    """Label every shard of in_dir into out_dir; returns (deterministic report, timings)."""
    offline_hash = (
        check_same_simulator(gripper, sim, offline_dir) if offline_dir is not None else None
    )
    out_dir.mkdir(parents=True, exist_ok=True)
    tasks, done = plan(in_dir, out_dir, objects_dir, parts_dir, gripper, sim, spacing)
    results: dict[str, ResimResult] = run_shard_tasks(
        resimulate_object, tasks, done, out_dir, desc, workers=workers, progress=progress
    )
    errors = {k: r.error for k, r in sorted(results.items()) if r.error}
    n_pos = n = 0
    for p in list_shards(out_dir):
        label = read_shard(p)[0].column("label").to_numpy(zero_copy_only=False)
        n += len(label)
        n_pos += int(label.sum())
    ran = [r for r in results.values() if not r.error]
    secs = sum(r.seconds for r in ran)
    report = {
        "sim_params_hash": sim_params_hash(gripper, sim),
        "offline_labels_sim_hash": offline_hash,  # equal to ours, or imported:* (another simulator)
        "n_objects": len(list_shards(out_dir)),
        "n_grasps": n,
        "success_rate": round(n_pos / n, 4) if n else None,
        "objects_failed": errors,
    }
    timings = {
        "objects_resumed": len(done),
        "objects_run": len(ran),
        "cpu_seconds": round(secs, 2),
        "grasps_per_cpu_second": round(sum(r.n for r in ran) / secs, 2) if secs else None,
    }
    return report, timings


@dataclass(frozen=True)
class Simulation:
    """Everything re-simulating a folder of generated grasps needs besides the folder: the objects
    and their parts, the offline labels (whose simulator hash must be ours), the gripper and the
    simulator. The evaluation and the experiments simulate several folders with one of these."""

    objects_dir: Path
    parts_dir: Path
    offline_dir: Path | None
    gripper: GripperDescription
    sim: SimParams
    spacing: float
    workers: int = 0

    def run(
        self, in_dir: Path, out_dir: Path, desc: str = "resimulate", progress: bool = True
    ) -> tuple[dict, dict]:
        """`run_resimulate` of in_dir into out_dir: (deterministic report, timings)."""
        return run_resimulate(
            in_dir=in_dir,
            out_dir=out_dir,
            objects_dir=self.objects_dir,
            parts_dir=self.parts_dir,
            offline_dir=self.offline_dir,
            gripper=self.gripper,
            sim=self.sim,
            spacing=self.spacing,
            workers=self.workers,
            progress=progress,
            desc=desc,
        )


@dataclass(frozen=True)
class ResimulateParams:
    """`resimulate:` section of params.yaml (the simulator itself is the shared `sim:` section)."""

    workers: int  # simulation processes; 0 = all cores

    def validate(self) -> None:
        if self.workers < 0:
            raise ValueError(f"workers must be >= 0 (0 = all cores), got {self.workers}")
