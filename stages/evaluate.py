"""Stage `evaluate`: generate, score and simulate grasps on the held-out test objects; precision-
coverage curves and AUC for the on-generator discriminator, the offline one and no discriminator."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from opengraspgen.cli import ObjectsOpt, ParamsOpt, check_out_dir, check_out_file, user_errors
from opengraspgen.config import load_section
from opengraspgen.evaluation.evaluate import EvaluateParams, run_evaluate
from opengraspgen.grippers import GripperParams
from opengraspgen.io import replace_dir, write_json
from opengraspgen.labels.sampler import SamplerParams
from opengraspgen.model.checkpoint import verify_checkpoint
from opengraspgen.pointcloud import CloudParams
from opengraspgen.sim import SimParams

app = typer.Typer(add_completion=False, help=__doc__)


@app.command()
def main(
    params: ParamsOpt = Path("params.yaml"),
    objects: ObjectsOpt = Path("data/objects"),
    parts: Annotated[Path, typer.Option(help="Output folder of the `decompose` stage.")] = Path(
        "data/decompose"
    ),
    offline: Annotated[Path, typer.Option(help="Offline label shards (ground truth).")] = Path(
        "data/label/shards"
    ),
    generator: Annotated[Path, typer.Option(help="Generator checkpoint.")] = Path(
        "data/train_generator"
    ),
    disc_on_generator: Annotated[
        Path, typer.Option(help="On-generator discriminator checkpoint.")
    ] = Path("data/train_discriminator/on_generator"),
    disc_offline: Annotated[
        Path, typer.Option(help="Offline-only discriminator checkpoint.")
    ] = Path("data/train_discriminator/offline"),
    work: Annotated[
        Path, typer.Option(help="Folder this stage owns (generated + simulated shards).")
    ] = Path("data/evaluate"),
    metrics: Annotated[Path, typer.Option(help="Metrics JSON.")] = Path(
        "reports/evaluate/metrics.json"
    ),
    curves: Annotated[
        Path, typer.Option(help="Folder of precision-coverage curves, one JSON per ranking.")
    ] = Path("reports/evaluate/curves"),
) -> None:
    """Evaluate the trained models on the test split, in simulation."""
    with user_errors():
        check_out_dir(work, "--work")
        check_out_dir(curves, "--curves")
        check_out_file(metrics, "--metrics")
        for ckpt, kind in (
            (generator, "generator"),
            (disc_on_generator, "discriminator"),
            (disc_offline, "discriminator"),
        ):
            verify_checkpoint(ckpt, kind)  # before the hour of sampling and simulating, not after
        ep = load_section(params, "evaluate", EvaluateParams)
        clouds = load_section(params, "clouds", CloudParams)
        gripper = load_section(params, "gripper", GripperParams).load()
        sim = load_section(params, "sim", SimParams)
        sampler = load_section(params, "sampler", SamplerParams)
        m, points, report = run_evaluate(
            objects_dir=objects,
            parts_dir=parts,
            offline_dir=offline,
            generator_dir=generator,
            disc_dirs={"on_generator": disc_on_generator, "offline": disc_offline},
            work_dir=work,
            clouds=clouds,
            gripper=gripper,
            sim=sim,
            spacing=sampler.surface_spacing,
            p=ep,
        )
        write_json(metrics, m)
        with replace_dir(curves, "evaluate", ("*.json",)) as staging:
            for name in sorted({pt["ranking"] for pt in points}):
                write_json(staging / f"{name}.json", [pt for pt in points if pt["ranking"] == name])
        write_json(work / "report.json", report)
    typer.echo(
        "evaluate: AUC on_generator {a} / offline {b} / no_discriminator {c}; top-10 precision {d}".format(
            a=m.get("auc/on_generator"),
            b=m.get("auc/offline"),
            c=m.get("auc/no_discriminator"),
            d=m.get("precision_top10/on_generator"),
        )
    )


if __name__ == "__main__":
    app()
