"""`make bench-label`: labelling throughput, parallel efficiency and CoACD time on the default
YCB objects, with the calibrated protocol of params.yaml -> reports/bench/label.json.

- grasps_per_second_per_core: for each YCB object, sample + simulate `--grasps` candidates in this
  process (one core), grasps / wall seconds, the fastest of `--repeats` identical passes (on a
  shared VM a single pass varies by +-10 %; the first pass's median is reported too); the median
  over objects. Simulation-only rates are reported too.
- parallel_efficiency_2: the same label tasks through the real executor with 2 processes vs 1:
  T1 / (2 * T2), each the fastest of `--repeats` runs.
- coacd_seconds_median: CoACD wall time per YCB mesh at the params' decomposition setting, taken
  from a fresh (uncached) run on `--coacd-objects` meshes; hull-volume ratio and part counts are
  reported as the quality.
"""

from __future__ import annotations

import dataclasses
import platform
import shutil
import statistics
import tempfile
import time
from pathlib import Path
from typing import Annotated

import numpy as np
import typer

from opengraspgen.config import load_section, load_sections
from opengraspgen.executors import run_tasks
from opengraspgen.grippers import GripperParams
from opengraspgen.io import derive_seed, write_json
from opengraspgen.labels.label import LabelTask, label_object
from opengraspgen.labels.sampler import SamplerParams, sample_antipodal
from opengraspgen.labels.simulate import sim_object
from opengraspgen.objects.manifest import load_object_mesh, read_manifest
from opengraspgen.parts.decompose import DecomposeParams, decompose_mesh
from opengraspgen.parts.format import load_parts
from opengraspgen.shards import ShardMeta
from opengraspgen.sim import ShakeSimulator, SimParams, sim_params_hash

app = typer.Typer(add_completion=False, help=__doc__)


def _per_object_rate(mesh, parts, rec, gripper, sampler, sim, seed):
    t0 = time.perf_counter()
    sample = sample_antipodal(mesh, gripper, sampler, np.random.default_rng(seed))
    t1 = time.perf_counter()
    batch = ShakeSimulator(gripper, sim, sim_object(rec, parts)).run(sample.poses)
    t2 = time.perf_counter()
    n = len(sample.poses)
    return {
        "id": rec.id,
        "grasps": n,
        "grasps_per_second": round(n / (t2 - t0), 2),
        "sim_grasps_per_second": round(n / (t2 - t1), 2),
        "sample_seconds": round(t1 - t0, 3),
        "success_rate": round(float(np.mean(batch.outcome == 0)), 3) if n else None,
        "steps_per_second": round(float(np.sum(batch.steps)) / (t2 - t1), 1),
    }


def _single_core(
    recs, objects: Path, parts: Path, gripper, sampler, sim, repeats: int
) -> tuple[list, list]:
    """Per object: sample + simulate in this process, `repeats` identical passes; the fastest and
    the first pass's rate."""
    per_object, first_pass = [], []
    for rec in recs:
        mesh, p = load_object_mesh(objects, rec), load_parts(parts, rec.id)
        passes = [
            _per_object_rate(mesh, p, rec, gripper, sampler, sim, derive_seed(0, rec.id))
            for _ in range(repeats)
        ]
        first_pass.append(passes[0]["grasps_per_second"])
        best = max(
            passes, key=lambda r: r["grasps_per_second"]
        )  # identical work; the fastest is the least disturbed
        per_object.append(
            {**best, "passes_grasps_per_second": [r["grasps_per_second"] for r in passes]}
        )
        typer.echo(
            f"  {rec.id}: {best['grasps_per_second']} grasps/s (passes {per_object[-1]['passes_grasps_per_second']})"
        )
    return per_object, first_pass


def _parallel_walls(
    recs, objects: Path, parts: Path, gripper, sampler, sim, repeats: int
) -> dict[int, float]:
    """Wall seconds of the same label tasks through the real executor with 1 and 2 processes."""
    tmp = Path(tempfile.mkdtemp(prefix="bench-label-"))
    meta = ShardMeta(gripper.name, sim_params_hash(gripper, sim))
    walls: dict[int, float] = {}
    try:
        for workers in (1, 2):
            tasks = [
                LabelTask(
                    r,
                    str(objects),
                    str(parts),
                    str(tmp / f"{workers}-{r.id}.parquet"),
                    gripper,
                    sampler,
                    sim,
                    derive_seed(0, r.id),
                    meta,
                )
                for r in recs
            ]
            for _ in range(repeats):
                t0 = time.perf_counter()
                for _ in run_tasks(
                    label_object, tasks, "local", workers, f"{workers} proc", progress=False
                ):
                    pass
                walls[workers] = min(walls.get(workers, np.inf), time.perf_counter() - t0)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return walls


def _coacd_times(recs, objects: Path, dec: DecomposeParams) -> list[dict]:
    """A fresh (uncached) decomposition of each mesh: seconds, method, parts, hull-volume ratio."""
    coacd = []
    for rec in recs:
        d = decompose_mesh(load_object_mesh(objects, rec), dec)
        coacd.append(
            {
                "id": rec.id,
                "seconds": round(d.seconds, 2),
                "method": d.method,
                "n_parts": len(d.parts),
                "hull_volume_ratio": round(d.hull_volume_ratio, 3),
            }
        )
    return coacd


@app.command()
def main(
    params: Annotated[Path, typer.Option(help="params.yaml")] = Path("params.yaml"),
    objects: Annotated[Path, typer.Option(help="objects stage output")] = Path("data/objects"),
    parts: Annotated[Path, typer.Option(help="decompose stage output")] = Path("data/decompose"),
    out: Annotated[Path, typer.Option(help="JSON report to write")] = Path(
        "reports/bench/label.json"
    ),
    grasps: Annotated[int, typer.Option(help="candidates per object")] = 300,
    max_objects: Annotated[
        int, typer.Option(help="YCB objects to time (0 = all default ones)")
    ] = 0,
    parallel_objects: Annotated[int, typer.Option(help="objects in the 1-vs-2-process run")] = 8,
    coacd_objects: Annotated[
        int, typer.Option(help="YCB meshes decomposed fresh for timing (0 = all timed objects)")
    ] = 0,
    repeats: Annotated[
        int,
        typer.Option(
            help="timed passes per measurement; the fastest counts (a shared VM's "
            "neighbours only ever slow a pass down)"
        ),
    ] = 2,
) -> None:
    """Measure labelling throughput and CoACD time; write reports/bench/label.json."""
    gripper = load_section(params, "gripper", GripperParams).load()
    sampler = dataclasses.replace(load_section(params, "sampler", SamplerParams), n_grasps=grasps)
    P = load_sections(params, sim=SimParams, decompose=DecomposeParams)
    sim, dec = P.sim, P.decompose
    recs = [r for r in read_manifest(objects) if r.ok and r.source == "ycb"]
    if not recs:
        raise typer.BadParameter(
            f"{objects}: no YCB objects in the manifest (run `dvc repro decompose`)"
        )
    if max_objects:
        recs = recs[:max_objects]

    per_object, first_pass = _single_core(recs, objects, parts, gripper, sampler, sim, repeats)
    walls = _parallel_walls(recs[:parallel_objects], objects, parts, gripper, sampler, sim, repeats)
    coacd = _coacd_times(recs[: coacd_objects or len(recs)], objects, dec)

    rates = [o["grasps_per_second"] for o in per_object]
    result = {
        "grasps_per_second_per_core": round(statistics.median(rates), 2),
        "grasps_per_second_per_core_first_pass": round(statistics.median(first_pass), 2),
        "repeats": repeats,
        "sim_grasps_per_second_per_core": round(
            statistics.median(o["sim_grasps_per_second"] for o in per_object), 2
        ),
        "parallel_efficiency_2": round(walls[1] / (2 * walls[2]), 3),
        "parallel_wall_seconds": {str(k): round(v, 2) for k, v in walls.items()},
        "coacd_seconds_median": round(statistics.median(c["seconds"] for c in coacd), 2),
        "coacd_parts_median": statistics.median(c["n_parts"] for c in coacd),
        "coacd_hull_volume_ratio_median": round(
            statistics.median(c["hull_volume_ratio"] for c in coacd), 3
        ),
        "coacd": coacd,
        "per_object": per_object,
        "grasps_per_object": grasps,
        "machine": {
            "cpu_count": __import__("os").cpu_count(),
            "python": platform.python_version(),
            "processor": platform.machine(),
        },
        "sim_params_hash": sim_params_hash(gripper, sim),
    }
    write_json(out, result)
    typer.echo(
        f"grasps/s/core {result['grasps_per_second_per_core']}, efficiency(2) {result['parallel_efficiency_2']}, "
        f"CoACD median {result['coacd_seconds_median']} s -> {out}"
    )


if __name__ == "__main__":
    app()
