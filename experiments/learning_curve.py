"""The generator's learning curve against the number of training objects (issue 13, deliver 5).

Trains the params' generator with `train_generator` itself, once per object count, on nested
subsets of the label stage's training objects (a seeded order; the first n), for the same number
of steps each (so the same wall time: a step's cost does not depend on how many objects there
are to draw from). Every run is measured on the same two sets, with the sampled (checkpoint)
weights, on each object's fixed complete cloud (`views.validation_example`):

- `held_out`: the validation objects (train-split objects whose id hash falls under
  `--val-fraction`; larger than the stage's 0.1, so fewer objects are left to train on but the
  measurement is less noisy). No run trains on them: this is generalising.
- `fit`: the first `--fit-objects` objects of the order, which every run trains on: fitting.

For each set: the mean translation / rotation error to the nearest positive and the coverage (as
the stage's validation), and the median closing-axis error to the positives whose TCP lies
within 1 cm (`metrics.axis_errors`, the issue's 10° bar). Nothing of the default DAG is changed:
a run trains on a temporary folder of links to the chosen objects' shards (objects without a
shard are left out by `learning.dataset.load_objects`).

    python -m experiments.learning_curve --counts 6,12,24,37 --steps 2000
"""

from __future__ import annotations

import dataclasses
import hashlib
import os
import tempfile
from pathlib import Path
from typing import Annotated

import numpy as np
import typer

from experiments.train_step import train_in_scratch
from opengraspgen import metrics
from opengraspgen.cli import dag_paths, read_kappa
from opengraspgen.config import load_section, load_sections
from opengraspgen.grippers import GripperParams
from opengraspgen.grippers.description import GripperDescription
from opengraspgen.io import write_json
from opengraspgen.learning import train_generator as tg
from opengraspgen.learning.dataset import ObjectGrasps, is_validation, load_objects
from opengraspgen.model.generator import GraspGenerator
from opengraspgen.pointcloud import CloudParams
from opengraspgen.shards import shard_name

app = typer.Typer(add_completion=False, help=__doc__)


def object_order(ids: list[str], seed: int) -> list[str]:
    """A seeded order of object ids, independent of the order they are listed in."""
    return sorted(ids, key=lambda i: hashlib.sha256(f"curve:{seed}:{i}".encode()).digest())


def link_shards(shards: Path, ids: list[str], out: Path) -> Path:
    """A folder of symlinks to the shards of `ids` (the training input of one run)."""
    out.mkdir(parents=True)
    for i in ids:
        os.symlink((shards / shard_name(i)).resolve(), out / shard_name(i))
    return out


def measure(
    model: GraspGenerator,
    objs: list[ObjectGrasps],
    clouds: CloudParams,
    kappa: float,
    gripper: GripperDescription,
    n: int,
    seed: int,
) -> dict:
    """Errors of n generated grasps per object against its positives, averaged over the objects
    that have one (`validation_poses`); the closing-axis median pools the grasps of all of them."""
    tcp = np.asarray(gripper.grasp_center, dtype=np.float64)
    trans, rot, cov, closing = [], [], [], []
    for _, gt, poses in tg.validation_poses(model, objs, clouds, kappa, n, seed):
        te, re = metrics.nearest_errors(poses, gt, gripper.symmetry)
        trans.append(float(np.mean(te)))
        rot.append(float(np.mean(re)))
        cov.append(float(metrics.coverage_matrix(poses, gt).any(0).mean()))
        closing.append(metrics.axis_errors(poses, gt, tcp)[0])
    if not trans:
        raise ValueError("none of the measured objects has a positive grasp")
    c = np.degrees(np.concatenate(closing))
    near = np.isfinite(c)
    return {
        "objects": len(trans),
        "trans_err_cm": round(100 * float(np.mean(trans)), 3),
        "rot_err_rad": round(float(np.mean(rot)), 4),
        "coverage": round(float(np.mean(cov)), 4),
        "near_share": round(float(near.mean()), 4),
        "closing_err_median_deg": round(float(np.median(c[near])), 2) if near.any() else None,
    }


@app.command()
@dag_paths()
def main(
    params: Path,
    objects: Path,
    shards: Path,
    kappa: Path,
    counts: Annotated[str, typer.Option(help="Comma-separated training-object counts.")] = (
        "6,12,24,37"
    ),
    steps: Annotated[int, typer.Option(help="Optimiser steps of every run.")] = 2000,
    val_fraction: Annotated[
        float, typer.Option(help="Share of the train split held out and measured (by id hash).")
    ] = 0.25,
    fit_objects: Annotated[
        int, typer.Option(help="Training objects measured for fit (in every run's subset).")
    ] = 4,
    grasps: Annotated[int, typer.Option(help="Generated grasps per object and measurement.")] = 200,
    out: Annotated[Path, typer.Option(help="Report JSON.")] = Path(
        "reports/bench/learning_curve.json"
    ),
) -> None:
    """Train one generator per object count (same steps) and measure held-out and fit sets."""
    k = read_kappa(kappa)
    p = load_section(params, "train_generator", tg.TrainGeneratorParams)
    p = dataclasses.replace(p, steps=steps, val_every=steps, val_fraction=val_fraction)
    P = load_sections(params, clouds=CloudParams, gripper=GripperParams)
    clouds, gripper = P.clouds, P.gripper.load()
    objs = load_objects(objects, {"offline": shards}, ("train",))
    held = [o for o in objs if is_validation(o.id, val_fraction)]
    pool = object_order([o.id for o in objs if not is_validation(o.id, val_fraction)], p.seed)
    wanted = sorted({int(c) for c in counts.split(",")})
    if not held or not wanted or wanted[0] < fit_objects or wanted[-1] > len(pool):
        raise typer.BadParameter(
            f"need {fit_objects} <= counts <= {len(pool)} training objects and >= 1 held-out "
            f"object (have {len(held)} at --val-fraction {val_fraction})",
            param_hint="--counts",
        )
    by_id = {o.id: o for o in objs}
    fit = [by_id[i] for i in pool[:fit_objects]]
    runs: list[dict] = []
    report = {
        "steps": steps,
        "grasps_per_object": p.grasps_per_object,
        "batch_objects": p.batch_objects,
        "held_out_ids": [o.id for o in held],
        "fit_ids": [o.id for o in fit],
        "runs": runs,
    }
    for n in wanted:
        with tempfile.TemporaryDirectory() as tmp:
            linked = link_shards(shards, pool[:n] + [o.id for o in held], Path(tmp) / "shards")
            _, timings, _, model = train_in_scratch(p, objects, linked, k, gripper, clouds)
        run = {
            "train_objects": n,
            "timings": timings,
            "held_out": measure(model, held, clouds, k, gripper, grasps, p.seed),
            "fit": measure(model, fit, clouds, k, gripper, grasps, p.seed),
        }
        runs.append(run)
        typer.echo(f"{n} objects: held-out {run['held_out']} | fit {run['fit']}")
        write_json(out, report)  # after every run: an interrupted curve keeps what it measured
    typer.echo(f"-> {out}")


if __name__ == "__main__":
    app()
