"""Stage `train_discriminator`: the grasp discriminator on the generator's frozen encoder.

`--variant on_generator` mixes re-simulated on-generator grasps with the offline labels (the
paper's recipe); `--variant offline` uses the offline labels only (the ablation baseline).
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from opengraspgen.cli import (
    ObjectsOpt,
    ParamsOpt,
    check_inputs,
    check_out_dir,
    check_out_file,
    user_errors,
)
from opengraspgen.config import load_section
from opengraspgen.io import check_dir, write_json
from opengraspgen.learning.train_discriminator import TrainDiscriminatorParams, train_discriminator
from opengraspgen.model.checkpoint import CHECKPOINT_FILES, checkpoint_owner
from opengraspgen.pointcloud import CloudParams

app = typer.Typer(add_completion=False, help=__doc__)


@app.command()
def main(
    variant: Annotated[str, typer.Option(help="on_generator | offline")] = "on_generator",
    params: ParamsOpt = Path("params.yaml"),
    objects: ObjectsOpt = Path("data/objects"),
    offline: Annotated[Path, typer.Option(help="Offline label shards.")] = Path(
        "data/label/shards"
    ),
    on_generator: Annotated[Path, typer.Option(help="Re-simulated on-generator shards.")] = Path(
        "data/resimulate/shards"
    ),
    generator: Annotated[Path, typer.Option(help="Generator checkpoint folder.")] = Path(
        "data/train_generator"
    ),
    out: Annotated[
        Path | None, typer.Option(help="Checkpoint folder [data/train_discriminator/<variant>].")
    ] = None,
    plots: Annotated[
        Path | None,
        typer.Option(help="Curves folder [reports/train_discriminator/<variant>/plots]."),
    ] = None,
    metrics: Annotated[
        Path | None,
        typer.Option(help="Metrics JSON [reports/train_discriminator/<variant>/metrics.json]."),
    ] = None,
    timings: Annotated[
        Path | None,
        typer.Option(help="Timings JSON [reports/train_discriminator/<variant>/timings.json]."),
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
        check_out_dir(out)
        check_out_dir(plots, "--plots")
        check_out_file(metrics, "--metrics")
        check_out_file(timings, "--timings")
        tp = load_section(params, "train_discriminator", TrainDiscriminatorParams)
        clouds = load_section(params, "clouds", CloudParams)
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
            clouds=clouds,
            p=tp,
            out_dir=out,
            plots_dir=plots,
        )
        if result:
            write_json(metrics, result)
            write_json(timings, tim)
    typer.echo(f"train_discriminator ({variant}): {result}")


if __name__ == "__main__":
    app()
