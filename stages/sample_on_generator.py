"""Stage `sample_on_generator`: the trained generator's grasps on the training objects (complete and
partial clouds), unlabelled, one Parquet shard per object with the generator's score."""

from __future__ import annotations

from pathlib import Path

import typer

from opengraspgen.cli import check_inputs, check_outputs, dag_paths, user_errors
from opengraspgen.config import load_sections
from opengraspgen.grippers import GripperParams
from opengraspgen.io import write_json
from opengraspgen.learning.dataset import records_of
from opengraspgen.learning.sample_on_generator import SampleParams, run_sampling
from opengraspgen.pointcloud import CloudParams
from opengraspgen.sim import SimParams

app = typer.Typer(add_completion=False, help=__doc__)


@app.command()
@dag_paths("sample_on_generator")
def main(params: Path, objects: Path, generator: Path, out: Path, report: Path) -> None:
    """Sample N grasps per training object and cloud kind from the generator."""
    with user_errors():
        check_outputs(folders={"out": out}, files={"report": report})
        P = load_sections(
            params,
            sample_on_generator=SampleParams,
            clouds=CloudParams,
            gripper=GripperParams,
            sim=SimParams,
        )
        check_inputs(objects=objects, generator=generator)
        rep = run_sampling(
            records=records_of(objects, ("train",)),
            objects_dir=objects,
            generator_dir=generator,
            out_dir=out,
            clouds=P.clouds,
            gripper=P.gripper.load(),
            sim=P.sim,
            p=P.sample_on_generator,
        )
        write_json(report, rep)
    typer.echo(f"sample_on_generator: {rep['n_grasps']} grasps on {rep['n_objects']} objects")


if __name__ == "__main__":
    app()
