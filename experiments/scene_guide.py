"""`make bench-scene-guide`: does steering the sampling clear of the table (and of the cloud
filter) hand a robot better grasps than sampling again? -> reports/bench/scene_guide.json.

`infer --scene` draws 200 grasps and drops those that hit the scene; a generator that learnt
objects floating free sends most of them under the table, so it samples again (up to 6 tries)
until 10 survive. The guided sampler (`predict`'s `guide_steps`, `GraspPredictor.guide`)
instead checks each grasp's predicted end pose against the scene and the cloud filter at the
last reverse steps and re-draws the ones that fail from those that pass: a particle filter
whose target is the generator's distribution restricted to grasps the checks keep.

On the evaluation's table units (each test object in its stable pose on a table, complete and
partial clouds with the table in view: `evaluation.table`), for each sampler as `infer --scene`
runs it (the cloud filter, the scene check, up to 6 tries until 10 grasps, the top 10 by the
on-generator discriminator), the top 10 are simulated with the evaluation's simulator; one whose
open gripper reaches below the table top fails (`table_collisions`). Per sampler: the units
with >= 10 grasps, the tries, the mean top-10 success over the units with grasps, and the
paired difference (guided - tries) over the units where both return grasps, with its 95 %
bootstrap interval. Per object: how many of its labelled positives clear the table in that pose
(a grasp the table rules out cannot be handed over, however the sampler is steered).

`--setting floating` asks the same of the evaluation's floating units (`evaluation.clouds`: no
table, one try as `infer` makes): the guide then steers by the cloud filter alone.
~3 min per setting on 2 cores.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Annotated

import numpy as np
import typer

from experiments.common import evaluation_setup
from opengraspgen.cli import dag_paths, user_errors
from opengraspgen.deploy.cloud_filter import DEFAULT as FILTER_DEFAULT
from opengraspgen.deploy.infer import tries_for
from opengraspgen.deploy.predictor import SCENE_GUIDE_STEPS, GraspPredictor
from opengraspgen.deploy.scene import DEFAULT as SCENE_DEFAULT
from opengraspgen.evaluation.clouds import unit_cloud
from opengraspgen.evaluation.intervals import paired_ratio_difference
from opengraspgen.evaluation.table import stable_pose, table_collisions, unit_table
from opengraspgen.io import replace_dir, write_json
from opengraspgen.learning.sample_on_generator import unsimulated_table
from opengraspgen.outcomes import Outcome
from opengraspgen.pointcloud import NotVisibleError
from opengraspgen.provenance import MODEL_LIBRARIES
from opengraspgen.shards import (
    SHARD_FILES,
    ShardMeta,
    libraries_json,
    read_shard,
    shard_name,
    write_shard,
)
from opengraspgen.sim import sim_params_hash

app = typer.Typer(add_completion=False, help=__doc__)
BENCH, WORK = Path("reports/bench"), Path("data/bench/scene_guide")
TOP = 10  # the hand-over: the discriminator's top 10
OWNER = "bench-scene-guide"


def unit_input(o, kind: str, S, seed: int, table: bool) -> dict:
    """One unit's cloud (N, 3) and scene (M, 3 or None) in the cloud's frame, its to_cloud (mesh
    -> that frame) and its stable pose (table units; None floating)."""
    if table:
        t = unit_table(o, kind, S.clouds, S.kappa, seed)
        ex, pose = t.ex, t.pose
        scene = t.scene @ ex.to_cloud[:3, :3].T + ex.to_cloud[:3, 3]
    else:
        ex, pose, scene = unit_cloud(o, kind, S.clouds, S.kappa, seed), None, None
    return {"points": ex.points / S.kappa, "scene": scene, "to_cloud": ex.to_cloud, "pose": pose}


def hand_over(pred, u: dict, gripper, steps: int, seed: int) -> dict:
    """The top TOP grasps (mesh frame) as infer hands them over, with `steps` guide steps."""
    scene = None if u["scene"] is None else (u["scene"], gripper, SCENE_DEFAULT)
    tries = tries_for(scene)  # as infer
    p, n = pred.predict_tries(
        u["points"],
        *tries,
        seed=seed,
        n_samples=200,
        top_k=TOP,
        cloud_filter=(gripper, FILTER_DEFAULT),
        scene=scene,
        guide_steps=steps,
    )
    poses = np.linalg.inv(u["to_cloud"])[None] @ p.poses
    return {"poses": poses, "tries": n, "held": np.zeros(len(poses), dtype=bool)}


def simulate(S, units: list[dict], name: str, objects: list[str], work: Path) -> None:
    """Simulate every unit's `name` grasps (one shard per object) into u[name]["held"]; a
    grasp reaching below the table top of a table unit fails."""
    meta = ShardMeta(
        S.gripper.name,
        sim_params_hash(S.gripper, S.sim),
        libraries=libraries_json(MODEL_LIBRARIES),
    )
    gen, sim = work / name / "generated", work / name / "simulated"
    with replace_dir(gen, OWNER, SHARD_FILES) as staging:
        for oid in objects:
            poses = [u[name]["poses"] for u in units if u["object"] == oid]
            poses = np.concatenate(poses + [np.zeros((0, 4, 4))])
            if len(poses):
                table = unsimulated_table(oid, poses, np.zeros(len(poses)))
                write_shard(staging / shard_name(oid), table, meta)
    S.simulation.run(gen, sim, f"simulate ({name})")
    for oid in objects:
        rows = [u for u in units if u["object"] == oid]
        if not (sim / shard_name(oid)).exists():
            continue
        table, _ = read_shard(sim / shard_name(oid))
        held = table.column("outcome").to_numpy(zero_copy_only=False) == int(Outcome.HELD)
        at = 0
        for u in rows:
            k = len(u[name]["poses"])
            ok = held[at : at + k]
            if u["pose"] is not None:
                ok = ok & ~table_collisions(u[name]["poses"], u["pose"], S.gripper)
            u[name]["held"], at = ok, at + k


def summarise(units: list[dict], kinds, bootstrap: int, seed: int) -> dict:
    summary = {}
    for name in kinds:
        got = [u for u in units if len(u[name]["poses"])]
        summary[name] = {
            "units": len(units),
            "units_with_10": sum(len(u[name]["poses"]) >= TOP for u in units),
            "units_with_none": len(units) - len(got),
            "tries_mean": round(float(np.mean([u[name]["tries"] for u in units])), 2),
            "precision_top10": round(float(np.mean([u[name]["held"].mean() for u in got])), 4),
        }
    both = [u for u in units if all(len(u[n]["poses"]) for n in kinds)]
    prec = lambda name: np.array([u[name]["held"].mean() for u in both])
    ones = np.ones(len(both))
    diff = paired_ratio_difference((prec("guided"), ones), (prec("tries"), ones), bootstrap, seed)
    summary["guided-tries"] = {
        "units": len(both),
        **{k: round(v, 4) if math.isfinite(v) else None for k, v in diff.items()},
    }
    return summary


@app.command()
@dag_paths()
def main(
    guide_steps: Annotated[
        int, typer.Option(help="The guided sampler's reverse steps (predict's guide_steps).")
    ] = SCENE_GUIDE_STEPS,
    setting: Annotated[
        str, typer.Option(help="table: the objects on a table; floating: as the evaluation.")
    ] = "table",
    *,
    params: Path,
    objects: Path,
    parts: Path,
    offline: Path,
    generator: Path,
    disc_on_generator: Path,
    out: Annotated[Path, typer.Option(help="Report JSON.")] = BENCH / "scene_guide.json",
    work: Annotated[Path, typer.Option(help="Scratch folder (owned).")] = WORK,
) -> None:
    """Hand-over grasps of the evaluation's units from both samplers, simulated."""
    with user_errors():
        if setting not in ("table", "floating"):
            raise ValueError(f"--setting must be table or floating, got {setting!r}")
        S = evaluation_setup(params, objects, parts, offline, generator, disc_on_generator)
        ep, gripper, test = S.ep, S.gripper, S.groups["test"]
        pred = GraspPredictor.load(generator, disc_on_generator)
        kinds = {"tries": 0, "guided": guide_steps}  # name: predict's guide_steps
        units, per_object = [], {}
        for oid, o in test.items():
            for kind in ep.cloud_kinds:
                try:
                    u = unit_input(o, kind, S, ep.seed, setting == "table")
                except NotVisibleError:
                    continue
                u |= {"object": oid, "kind": kind}
                for name, steps in kinds.items():
                    u[name] = hand_over(pred, u, gripper, steps, ep.seed)
                units.append(u)
            if setting == "table":
                clear = ~table_collisions(o.positives(), stable_pose(o.mesh), gripper)
                per_object[oid] = {"positives": len(clear), "clear_of_table": int(clear.sum())}
        for name in kinds:
            simulate(S, units, name, list(test), work / setting)
        summary = summarise(units, kinds, ep.bootstrap, ep.seed)
        report = {
            "setting": setting,
            "guide_steps": guide_steps,
            "summary": summary,
            "objects": per_object,
            "units": [  # per sampler: [held, handed over, tries]
                {
                    "object": u["object"],
                    "kind": u["kind"],
                    **{
                        n: [int(u[n]["held"].sum()), len(u[n]["poses"]), u[n]["tries"]]
                        for n in kinds
                    },
                }
                for u in units
            ],
        }
        write_json(out, report)
    typer.echo(summary)


if __name__ == "__main__":
    app()
