"""`make bench-paper-protocol`: the GraspGen paper's evaluation protocol beside ours ->
reports/bench/paper_protocol.json.

The paper draws 2 000 grasps per object, simulates every one (precision = simulated success),
counts coverage as the share of the object's labelled positives that have a predicted grasp
within 1 cm (nearest neighbour), and reports the area under that precision-coverage curve
(GraspGen 0.947 on Franka-ACRONYM; M2T2 0.636, SE3-Diff 0.200; on-generator 0.947 vs offline
0.886 discriminator). Our evaluation draws 200 per cloud, so its coverage and AUC cannot stand
beside those. This bench samples `--grasps` (2 000) grasps per test object from its complete
cloud (the evaluation's seeds, clouds and noise scale), simulates them with the evaluation's
simulator, and scores them with the evaluation's metrics (`evaluate.set_metrics`: the same
curve, AUC, coverage radius and rankings) for the on-generator and the offline discriminator
and the generator's own score (no discriminator). ~44 000 trials on the 22 default test
objects: ~10 min on 2 cores.
"""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path
from typing import Annotated

import typer

from experiments.common import evaluation_setup, sample_and_simulate
from opengraspgen.cli import dag_paths, user_errors
from opengraspgen.evaluation.evaluate import load_units, set_metrics
from opengraspgen.io import write_json
from opengraspgen.learning.sample_on_generator import SampleParams
from opengraspgen.model.discriminator import load_discriminator

app = typer.Typer(add_completion=False, help=__doc__)
RANKINGS = ("on_generator", "offline", "no_discriminator", "random", "oracle")
BENCH, WORK = Path("reports/bench"), Path("data/bench/paper_protocol")


@app.command()
@dag_paths()
def main(
    grasps: Annotated[int, typer.Option(help="Grasps per object (the paper: 2000).")] = 2000,
    *,
    params: Path,
    objects: Path,
    parts: Path,
    offline: Path,
    generator: Path,
    disc_offline: Path,
    disc_on_generator: Path,
    out: Annotated[Path, typer.Option(help="Report JSON.")] = BENCH / "paper_protocol.json",
    work: Annotated[Path, typer.Option(help="Scratch folder (owned).")] = WORK,
) -> None:
    """Sample, simulate and score `--grasps` grasps per test object, as the paper does."""
    with user_errors():
        S = evaluation_setup(params, objects, parts, offline, generator, disc_on_generator)
        ep, test = S.ep, S.groups["test"]
        discs = {
            "on_generator": load_discriminator(disc_on_generator, S.device),
            "offline": load_discriminator(disc_offline, S.device),
        }
        sample = SampleParams(
            ep.seed,
            grasps,
            ("complete",),
            ep.score_draws,
            ep.threads,
            ep.device,
            ep.noise_scale,
            ep.sample_steps,
        )
        simulated = sample_and_simulate(
            S, test, objects, generator, work, sample, "simulate (paper protocol)"
        )
        units = load_units(simulated, test, S.clouds, S.kappa, ep.seed)
        p = replace(ep, cloud_kinds=("complete",), grasps_per_cloud=grasps)
        m, _, _, _ = set_metrics(units, discs, S.kappa, S.device, p, S.gripper, True, False)
        keys = [f"auc/{r}" for r in RANKINGS] + [f"coverage/{r}" for r in ("on_generator",)]
        keys += ["success_rate", "precision_top10/on_generator", "collision_share"]
        keys += [f"auc_ci95_{s}/{r}" for r in RANKINGS[:3] for s in ("low", "high")]
        keys += [f"auc_diff/on_generator-offline/{k}" for k in ("estimate", "low", "high")]
        report = {
            "objects": len(units),
            "grasps_per_object": grasps,
            "cloud": "complete",
            "noise_scale": ep.noise_scale,
            "trans_radius_m": ep.trans_radius,
            "metrics": {
                k: (round(m[k], 4) if isinstance(m.get(k), float) and math.isfinite(m[k]) else None)
                for k in keys
            },
            "paper": {"graspgen_auc": 0.947, "offline_auc": 0.886, "m2t2": 0.636, "se3_diff": 0.2},
        }
        write_json(out, report)
    typer.echo(report)


if __name__ == "__main__":
    app()
