"""Stage `train_generator`: the DDPM grasp generator on the offline positives of the train split.

Runs on CPU by default; under torchrun it trains data-parallel (DDP), e.g.
  torchrun --standalone --nproc_per_node=2 -m stages.train_generator
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from opengraspgen.cli import (
    KappaOpt,
    ObjectsOpt,
    ParamsOpt,
    ShardsOpt,
    check_inputs,
    check_out_dir,
    check_out_file,
    read_kappa,
    user_errors,
)
from opengraspgen.config import load_section
from opengraspgen.grippers import GripperParams
from opengraspgen.io import check_dir, write_json
from opengraspgen.learning.train_generator import TrainGeneratorParams, train_generator
from opengraspgen.model.checkpoint import CHECKPOINT_FILES, checkpoint_owner
from opengraspgen.pointcloud import CloudParams

app = typer.Typer(add_completion=False, help=__doc__)


@app.command()
def main(
    params: ParamsOpt = Path("params.yaml"),
    objects: ObjectsOpt = Path("data/objects"),
    shards: ShardsOpt = Path("data/label/shards"),
    kappa: KappaOpt = Path("reports/kappa/kappa.json"),
    out: Annotated[Path, typer.Option(help="Checkpoint folder this stage owns.")] = Path(
        "data/train_generator"
    ),
    plots: Annotated[Path, typer.Option(help="Folder of the loss/validation curves (CSV).")] = Path(
        "reports/train_generator/plots"
    ),
    metrics: Annotated[Path, typer.Option(help="Final training/validation metrics JSON.")] = Path(
        "reports/train_generator/metrics.json"
    ),
    timings: Annotated[
        Path, typer.Option(help="Wall-clock timings JSON (varies run to run).")
    ] = Path("reports/train_generator/timings.json"),
) -> None:
    """Train the grasp generator and write its checkpoint (weights.pt + config.json).

    Example (a quick debug run): python -m stages.train_generator -p params.yaml
    """
    with user_errors():
        check_out_dir(out)
        check_out_dir(plots, "--plots")
        check_out_file(metrics, "--metrics")
        check_out_file(timings, "--timings")
        tp = load_section(params, "train_generator", TrainGeneratorParams)
        clouds = load_section(params, "clouds", CloudParams)
        gripper = load_section(params, "gripper", GripperParams).load()
        k = read_kappa(kappa)
        check_inputs(objects=objects, shards=shards)
        # Refused before the training, kept until the new checkpoint is complete (training.finish).
        check_dir(out, checkpoint_owner("generator"), CHECKPOINT_FILES)
        result, tim = train_generator(
            objects_dir=objects,
            shards_dir=shards,
            kappa=k,
            gripper=gripper,
            clouds=clouds,
            p=tp,
            out_dir=out,
            plots_dir=plots,
        )
        if result:
            write_json(metrics, result)
            write_json(timings, tim)
    typer.echo(f"train_generator: final loss {result.get('final_loss')}, val {result}")


if __name__ == "__main__":
    app()
