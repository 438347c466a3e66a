"""Stage `train_generator`: the DDPM grasp generator on the offline positives of the train split.

Runs on CPU by default; under torchrun it trains data-parallel (DDP), e.g.
  torchrun --standalone --nproc_per_node=2 -m stages.train_generator
"""

from __future__ import annotations

from pathlib import Path

import typer

from opengraspgen.cli import check_inputs, check_outputs, dag_paths, read_kappa, user_errors
from opengraspgen.config import load_sections
from opengraspgen.grippers import GripperParams
from opengraspgen.io import check_dir, write_json
from opengraspgen.learning.train_generator import TrainGeneratorParams, train_generator
from opengraspgen.model.checkpoint import CHECKPOINT_FILES, checkpoint_owner
from opengraspgen.pointcloud import CloudParams

app = typer.Typer(add_completion=False, help=__doc__)


@app.command()
@dag_paths("train_generator")
def main(
    params: Path,
    objects: Path,
    shards: Path,
    kappa: Path,
    out: Path,
    plots: Path,
    metrics: Path,
    timings: Path,
) -> None:
    """Train the grasp generator and write its checkpoint (weights.pt + config.json).

    Example (a quick debug run): python -m stages.train_generator -p params.yaml
    """
    with user_errors():
        check_outputs(
            folders={"out": out, "plots": plots}, files={"metrics": metrics, "timings": timings}
        )
        P = load_sections(
            params, train_generator=TrainGeneratorParams, clouds=CloudParams, gripper=GripperParams
        )
        k = read_kappa(kappa)
        check_inputs(objects=objects, shards=shards)
        # Refused before the training, kept until the new checkpoint is complete (training.finish).
        check_dir(out, checkpoint_owner("generator"), CHECKPOINT_FILES)
        result, tim = train_generator(
            objects_dir=objects,
            shards_dir=shards,
            kappa=k,
            gripper=P.gripper.load(),
            clouds=P.clouds,
            p=P.train_generator,
            out_dir=out,
            plots_dir=plots,
        )
        if result:
            write_json(metrics, result)
            write_json(timings, tim)
    typer.echo(f"train_generator: final loss {result.get('final_loss')}, val {result}")


if __name__ == "__main__":
    app()
