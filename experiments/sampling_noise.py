"""`make bench-sampling-noise`: do the generator's grasps hold more often when sampled colder?

The generator's reverse loop (`GraspGenerator.sample`, T = 10 DDPM steps) adds fresh noise of
the posterior's standard deviation at every step but the last. Scaling that noise by s < 1 is
the usual "low temperature" of a diffusion sampler: s = 1 is the trained DDPM sampler, s = 0
follows the posterior means from x_T ~ N(0, I). Colder samples sit nearer the modes the model
has learnt (more of them should hold) and spread less over the object (coverage may fall).

For each scale this bench samples the evaluation's grasps (`sample_on_generator.run_sampling`
with the evaluate section's seeds, clouds and counts: at s = 1 exactly the evaluation's grasps
of a run with `evaluate.noise_scale: 1`; every scale draws the same x_T and the same unit draws
z, scaled), simulates them with the evaluation's simulator and reports the evaluation's metrics
(`evaluate.set_metrics`: success, coverage, the on-generator top-10, axis errors, and all after
the cloud filter), for the test objects (YCB apart) and the fit sample of training objects,
with success differences against s = 1 and 95 % bootstrap intervals over the object x cloud
units. Choose the scale on the training objects (`fit`), then read the test objects.

Needs the default DAG's models, objects, parts and labels (`dvc repro train_discriminator`).
About 2 x 6800 grasps simulated per scale, ~1.5 min per scale on 2 cores.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path
from typing import Annotated

import typer

from experiments.align import variant_metrics
from experiments.common import evaluation_setup
from opengraspgen.cli import dag_paths, user_errors
from opengraspgen.evaluation.evaluate import load_units
from opengraspgen.io import derive_seed, write_json
from opengraspgen.learning.sample_on_generator import SampleParams, run_sampling
from opengraspgen.metrics import paired_rate_difference

app = typer.Typer(add_completion=False, help=__doc__)


@app.command()
@dag_paths()
def main(
    params: Path,
    objects: Path,
    parts: Path,
    offline: Path,
    generator: Path,
    disc_on_generator: Path,
    work: Annotated[Path, typer.Option(help="Scratch folder this bench owns.")] = Path(
        "data/bench/sampling_noise"
    ),
    out: Annotated[Path, typer.Option(help="Report JSON.")] = Path(
        "reports/bench/sampling_noise.json"
    ),
    scales: Annotated[
        str,
        typer.Option(
            help="Comma-separated noise scales in [0, 1] to try; 1 (the DDPM sampler as trained, "
            "the baseline of the differences) is always added."
        ),
    ] = "0.25,0.4,0.5,0.6,0.75",
    bootstrap: Annotated[int, typer.Option(help="Resamples of the intervals.")] = 2000,
) -> None:
    """Sample the evaluation's grasps at each noise scale and simulate them."""
    with user_errors():
        S = evaluation_setup(params, objects, parts, offline, generator, disc_on_generator)
        ep, clouds, gripper, sim, kappa, discs = S.ep, S.clouds, S.gripper, S.sim, S.kappa, S.discs
        device, simulation, test, fit = S.device, S.simulation, S.groups["test"], S.groups["fit"]
        values = sorted({1.0, *(float(s) for s in scales.split(",") if s.strip())}, reverse=True)
        sample = SampleParams(
            ep.seed,
            ep.grasps_per_cloud,
            ep.cloud_kinds,
            ep.score_draws,
            ep.threads,
            ep.device,
            sample_steps=ep.sample_steps,
        )
        for v in values:
            replace(sample, noise_scale=v).validate()
        report: dict = {"scales": values, "groups": {}}
        for group, objs in (("test", test), ("fit", fit)):
            dirs = {}
            for v in values:
                vdir = work / group / f"noise_{v:g}"
                run_sampling(
                    records=[o.record for o in objs.values()],
                    objects_dir=objects,
                    generator_dir=generator,
                    out_dir=vdir / "generated",
                    clouds=clouds,
                    gripper=gripper,
                    sim=sim,
                    p=replace(sample, noise_scale=v),
                )
                simulation.run(
                    vdir / "generated", vdir / "simulated", f"simulate {group} grasps (noise {v:g})"
                )
                dirs[f"{v:g}"] = vdir / "simulated"
            units = {v: load_units(d, objs, clouds, kappa, ep.seed) for v, d in dirs.items()}
            g: dict = {"metrics": {}, "ycb": {}, "success_minus_trained": {}}
            for v, us in units.items():
                g["metrics"][v], ycb, _ = variant_metrics(
                    us, discs, kappa, device, ep, gripper, ycb=group == "test"
                )
                if ycb is not None:
                    g["ycb"][v] = ycb
                if v != "1":
                    g["success_minus_trained"][v] = paired_rate_difference(
                        [u.success for u in us],
                        [u.success for u in units["1"]],
                        bootstrap,
                        derive_seed(ep.seed, "bench.noise", v),
                    )
            report["groups"][group] = g
        write_json(out, report)
    for group, g in report["groups"].items():
        for v, m in g["metrics"].items():
            d = g["success_minus_trained"].get(v)
            diff = f"  ({d['estimate']:+.4f} [{d['low']:+.4f}, {d['high']:+.4f}])" if d else ""
            typer.echo(
                f"{group} noise {v}: success {m['success_rate']}{diff}, coverage "
                f"{m['coverage/on_generator']}, top-10 {m['precision_top10/on_generator']}, "
                f"filtered {m['filtered/success_rate']}, closing {m['axis/closing_err_median_deg']}"
            )
    typer.echo(f"-> {out}")


if __name__ == "__main__":
    app()
