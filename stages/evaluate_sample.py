"""Stage `evaluate_sample` (the evaluation's step 1): the generator's grasps for one group of
objects, `test` (the held-out split), `fit` (a sample of the training objects) or `table`
(the test objects resting on a table, opengraspgen.evaluation.table)."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from opengraspgen.cli import check_inputs, check_outputs, dag_paths, user_errors
from opengraspgen.config import load_sections
from opengraspgen.evaluation.evaluate import EvaluateParams, sample_group, step_dir
from opengraspgen.grippers import GripperParams
from opengraspgen.pointcloud import CloudParams
from opengraspgen.sim import SimParams

app = typer.Typer(add_completion=False, help=__doc__)
GroupOpt = Annotated[str, typer.Option(help="test | fit | table (the test objects on a table)")]


@app.command()
@dag_paths("evaluate_sample")
def main(
    params: Path,
    objects: Path,
    offline: Path,
    generator: Path,
    group: GroupOpt = "test",
    out: Annotated[
        Path | None,
        typer.Option(help="Shard folder this stage owns (default: data/evaluate/GROUP/generated)."),
    ] = None,
) -> None:
    """Sample `evaluate.grasps_per_cloud` grasps per object of the group and cloud kind."""
    with user_errors():
        out = out or step_dir(group) / "generated"
        check_outputs(folders={"out": out})
        P = load_sections(
            params,
            evaluate=EvaluateParams,
            clouds=CloudParams,
            gripper=GripperParams,
            sim=SimParams,
        )
        check_inputs(objects=objects, offline=offline, generator=generator)
        rep = sample_group(
            group,
            objects_dir=objects,
            offline_dir=offline,
            generator_dir=generator,
            out_dir=out,
            clouds=P.clouds,
            gripper=P.gripper.load(),
            sim=P.sim,
            p=P.evaluate,
        )
    typer.echo(f"evaluate_sample ({group}): {rep['n_grasps']} grasps on {rep['n_objects']} objects")


if __name__ == "__main__":
    app()
