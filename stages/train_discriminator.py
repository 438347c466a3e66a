"""Stage `train_discriminator`: the grasp discriminator on the generator's frozen encoder.

`--variant on_generator` mixes re-simulated on-generator grasps with the offline labels (the
paper's recipe); `--variant offline` uses the offline labels only (the ablation baseline).
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from opengraspgen.cli import check_inputs, check_outputs, dag_paths, user_errors
from opengraspgen.config import load_sections
from opengraspgen.grippers import GripperParams
from opengraspgen.io import check_dir, write_json
from opengraspgen.learning.train_discriminator import TrainDiscriminatorParams, train_discriminator
from opengraspgen.model.checkpoint import CHECKPOINT_FILES, checkpoint_owner
from opengraspgen.pointcloud import CloudParams

app = typer.Typer(add_completion=False, help=__doc__)


@app.command()
@dag_paths("train_discriminator")
def main(
    params: Path,
    objects: Path,
    offline: Path,
    on_generator: Path,
    generator: Path,
    variant: Annotated[str, typer.Option(help="on_generator | offline")] = "on_generator",
    out: Annotated[
        Path | None,
        typer.Option(help="Checkpoint folder (default: data/train_discriminator/VARIANT)."),
    ] = None,
    plots: Annotated[
        Path | None,
        typer.Option(help="Curves folder (default: reports/train_discriminator/VARIANT/plots)."),
    ] = None,
    metrics: Annotated[
        Path | None,
        typer.Option(
            help="Metrics JSON (default: reports/train_discriminator/VARIANT/metrics.json)."
        ),
    ] = None,
    timings: Annotated[
        Path | None,
        typer.Option(
            help="Timings JSON (default: reports/train_discriminator/VARIANT/timings.json)."
        ),
    ] = None,
) -> None:
    """Train a discriminator and write its checkpoint, curves and metrics."""
    with user_errors():
        if variant not in ("on_generator", "offline"):
            raise ValueError(f"--variant must be on_generator or offline, got {variant!r}")
        out = out or Path("data/train_discriminator") / variant
        reports = Path("reports/train_discriminator") / variant
        plots, metrics = plots or reports / "plots", metrics or reports / "metrics.json"
        timings = timings or reports / "timings.json"
        check_outputs(
            folders={"out": out, "plots": plots}, files={"metrics": metrics, "timings": timings}
        )
        P = load_sections(
            params,
            train_discriminator=TrainDiscriminatorParams,
            clouds=CloudParams,
            gripper=GripperParams,
        )
        check_inputs(
            objects=objects,
            offline=offline,
            generator=generator,
            on_generator=on_generator if variant == "on_generator" else None,
        )
        # Refused before the training, kept until the new checkpoint is complete (training.finish).
        check_dir(out, checkpoint_owner("discriminator", variant), CHECKPOINT_FILES)
        result, tim = train_discriminator(
            variant=variant,
            objects_dir=objects,
            offline_dir=offline,
            on_generator_dir=on_generator if variant == "on_generator" else None,
            generator_dir=generator,
            clouds=P.clouds,
            gripper=P.gripper.load(),
            p=P.train_discriminator,
            out_dir=out,
            plots_dir=plots,
        )
        if result:
            write_json(metrics, result)
            write_json(timings, tim)
    typer.echo(f"train_discriminator ({variant}): {result}")


if __name__ == "__main__":
    app()
