"""The offline labelling job: sample candidates per object, label them (the MuJoCo shake test for a
parallel jaw, the analytic seal test for a suction cup), write one Parquet shard per object.

Resumable by construction: every shard carries a `resume_key` (hash of the object's mesh and
parts, the gripper, the sampler and simulator parameters, the seed, the code that labels an
object (`provenance.code_digest`) and the versions of the libraries that shape labels). On start, shards whose key
matches and whose rows pass their checksum are kept; stale or damaged shards of ours are
relabelled, and only the missing objects are labelled. The folder is the stage's own (see
`opengraspgen.io.claim_dir`): a file there that the stage did not write stops the run,
untouched. Each shard is deterministic, so an interrupted-then-resumed run ends byte-identical
to an uninterrupted one.
"""

from __future__ import annotations

import hashlib
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

import numpy as np

from opengraspgen.config import stable_hash
from opengraspgen.executors import run_shard_tasks
from opengraspgen.grippers import GripperDescription
from opengraspgen.io import OWNER_FILE, claim_dir, derive_seed, file_sha256, is_environment_error
from opengraspgen.labels.sampler import SamplerParams
from opengraspgen.labels.simulate import sample_grasps, simulate_poses
from opengraspgen.objects.manifest import SPLITS, ObjectRecord, load_object_mesh, read_manifest
from opengraspgen.outcomes import OUTCOME_NAMES, Outcome
from opengraspgen.parts.format import load_parts
from opengraspgen.provenance import LABEL_LIBRARIES, code_digest, library_versions
from opengraspgen.shards import (
    SHARD_FILES,
    ShardError,
    ShardMeta,
    list_shards,
    object_id_of,
    read_shard,
    read_shard_meta,
    shard_name,
    write_shard,
)
from opengraspgen.sim import SimParams, sim_params_hash


@dataclass(frozen=True)
class LabelParams:
    """`label:` section of params.yaml."""

    seed: int  # base seed; each object's seed is derived from it and the object id
    executor: Literal["local", "ray"]  # where trials run: local processes or a Ray cluster
    workers: int  # processes (local) or Ray tasks in flight; 0 = all cores
    ray_address: (
        str  # "" = start a private local Ray instance; else e.g. "auto" or "ray://host:10001"
    )
    splits: tuple[str, ...]  # which object splits to label, e.g. ["train", "test"]

    def validate(self) -> None:
        if self.workers < 0:
            raise ValueError(f"workers must be >= 0 (0 = all cores), got {self.workers}")
        unknown = sorted(set(self.splits) - set(SPLITS))
        if unknown or not self.splits:
            raise ValueError(
                f"splits: unknown split {unknown[0]!r} (known: {list(SPLITS)})"
                if unknown
                else f"splits: empty; name at least one of {list(SPLITS)}"
            )


@dataclass(frozen=True)
class LabelTask:
    record: ObjectRecord
    objects_dir: str
    parts_dir: str
    out_path: str
    gripper: GripperDescription
    sampler: SamplerParams
    sim: SimParams
    seed: int
    meta: ShardMeta


@dataclass(frozen=True)
class LabelResult:
    object_id: str
    n: int  # grasps labelled (counts per outcome are read back from the shards)
    steps: int
    seconds: float
    error: str = ""


def _outcome_counts(outcome: np.ndarray) -> dict[str, int]:
    return {OUTCOME_NAMES[int(o)]: int(np.sum(outcome == int(o))) for o in Outcome}


def label_object(task: LabelTask) -> LabelResult:
    """Sample, simulate and write one object's shard. Runs in a worker process.

    Any failure is returned as an error (never raised), so one bad object never stops the run."""
    t0 = time.perf_counter()
    rec = task.record
    try:
        mesh = load_object_mesh(task.objects_dir, rec)
        parts = load_parts(task.parts_dir, rec.id)
        rng = np.random.default_rng(task.seed)
        sample = sample_grasps(mesh, task.gripper, task.sampler, rng)
        table, steps = simulate_poses(
            rec, parts, task.gripper, task.sim, sample.poses, sample.clearance, "offline", mesh=mesh
        )
        write_shard(task.out_path, table, task.meta)
        return LabelResult(rec.id, len(sample.poses), steps, time.perf_counter() - t0)
    except Exception as e:
        if is_environment_error(e):  # a full disk is not a bad object: stop the run
            raise
        return LabelResult(rec.id, 0, 0, time.perf_counter() - t0, f"{type(e).__name__}: {e}")


def _parts_digest(parts: list[tuple[np.ndarray, np.ndarray]]) -> str:
    h = hashlib.sha256()
    for v, f in parts:
        h.update(np.ascontiguousarray(v, np.float64).tobytes())
        h.update(np.ascontiguousarray(f, np.int64).tobytes())
    return h.hexdigest()[:16]


def plan_tasks(
    objects_dir: Path,
    parts_dir: Path,
    out_dir: Path,
    gripper: GripperDescription,
    sampler: SamplerParams,
    sim: SimParams,
    params: LabelParams,
) -> tuple[list[LabelTask], list[str], dict[str, str]]:
    """Tasks still to run, ids already done, and objects skipped with the reason."""
    simhash = sim_params_hash(gripper, sim)
    claim_dir(
        out_dir, "label", SHARD_FILES
    )  # before anything is deleted: a foreign file stops the run
    records = [r for r in read_manifest(objects_dir) if r.ok and r.split in params.splits]
    skipped: dict[str, str] = {}
    tasks, done, keep = [], [], set()
    for rec in records:
        try:
            parts = load_parts(parts_dir, rec.id)
        except Exception as e:  # noqa: BLE001 - e.g. decomposition failed for this object
            skipped[rec.id] = f"no convex parts: {e}"
            continue
        seed = derive_seed(params.seed, rec.id)
        key = stable_hash(  # everything that determines this object's shard bytes
            {
                "mesh": file_sha256(Path(objects_dir) / rec.file),
                "parts": _parts_digest(parts),
                "record": rec,
                "gripper": gripper.name,
                "sampler": sampler,
                "sim": simhash,
                "seed": seed,
                "code": code_digest(label_object),
                "libraries": library_versions(LABEL_LIBRARIES),
            }
        )
        meta = ShardMeta(gripper.name, simhash, extra=(("resume_key", key), ("seed", str(seed))))
        path = out_dir / shard_name(rec.id)
        keep.add(path.name)
        if path.exists():
            try:
                if read_shard_meta(path).get("resume_key") == key:
                    read_shard(path)  # the rows too: a shard overwritten mid-file is relabelled
                    done.append(rec.id)
                    continue
            except ShardError:
                pass  # corrupt/truncated leftovers are relabelled
        tasks.append(
            LabelTask(
                rec, str(objects_dir), str(parts_dir), str(path), gripper, sampler, sim, seed, meta
            )
        )
    # The stage owns the folder (claim_dir checked that it holds only shards and our temp files):
    # drop stale shards (objects gone, inputs or code changed) and temp files.
    redo = {Path(t.out_path).name for t in tasks}
    for p in sorted(out_dir.iterdir()):
        if p.name != OWNER_FILE and (p.name not in keep or p.name in redo):
            p.unlink()
    return tasks, done, skipped


def summarize_shards(out_dir: Path) -> dict:
    """Per-object and total label statistics, read back from the shards (deterministic)."""
    per_object = {}
    totals = {name: 0 for name in OUTCOME_NAMES.values()}
    for path in list_shards(out_dir):
        table, _ = read_shard(path)
        outcome = table.column("outcome").to_numpy()
        counts = _outcome_counts(outcome)
        for k, v in counts.items():
            totals[k] += v
        per_object[object_id_of(path)] = {
            "n": len(outcome),
            "success_rate": round(float(np.mean(outcome == Outcome.HELD)), 4)
            if len(outcome)
            else None,
            "outcomes": counts,
        }
    n = sum(totals.values())
    return {
        "n_objects": len(per_object),
        "n_grasps": n,
        "success_rate": round(totals["held"] / n, 4) if n else None,
        "outcomes": totals,
        "per_object": per_object,
    }


def run_label(
    *,
    objects_dir: Path,
    parts_dir: Path,
    out_dir: Path,
    gripper: GripperDescription,
    sampler: SamplerParams,
    sim: SimParams,
    params: LabelParams,
    progress: bool = True,
) -> tuple[dict, dict]:
    """Label every selected object; returns (deterministic report, timings)."""
    out_dir.mkdir(parents=True, exist_ok=True)
    tasks, done, skipped = plan_tasks(
        objects_dir, parts_dir, out_dir, gripper, sampler, sim, params
    )
    results: dict[str, LabelResult] = run_shard_tasks(
        label_object,
        tasks,
        done,
        out_dir,
        "label",
        params.executor,
        params.workers,
        params.ray_address or None,
        progress,
    )
    errors = {k: r.error for k, r in results.items() if r.error}
    report = {
        "sim_params_hash": sim_params_hash(gripper, sim),
        "gripper": gripper.name,
        "objects_labelled": sorted([*done, *[k for k, r in results.items() if not r.error]]),
        "objects_failed": dict(sorted(errors.items())),
        "objects_skipped": dict(sorted(skipped.items())),
        **summarize_shards(out_dir),
    }
    ran = [r for r in results.values() if not r.error]
    seconds = sum(r.seconds for r in ran)
    grasps = sum(r.n for r in ran)
    timings = {
        "objects_resumed": len(done),
        "objects_run": len(ran),
        "grasps_run": grasps,
        "cpu_seconds": round(seconds, 3),
        "grasps_per_cpu_second": round(grasps / seconds, 2) if seconds else None,
        "steps_per_cpu_second": round(sum(r.steps for r in ran) / seconds, 1) if seconds else None,
    }
    return report, timings
