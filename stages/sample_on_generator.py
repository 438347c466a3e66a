"""Stage `sample_on_generator`: the trained generator's grasps on the training objects (complete and
partial clouds), unlabelled, one Parquet shard per object with the generator's score."""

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
from opengraspgen.grippers import GripperParams
from opengraspgen.io import write_json
from opengraspgen.learning.dataset import records_of
from opengraspgen.learning.sample_on_generator import SampleParams, run_sampling
from opengraspgen.pointcloud import CloudParams
from opengraspgen.sim import SimParams

app = typer.Typer(add_completion=False, help=__doc__)


@app.command()
def main(
    params: ParamsOpt = Path("params.yaml"),
    objects: ObjectsOpt = Path("data/objects"),
    generator: Annotated[Path, typer.Option(help="Generator checkpoint folder.")] = Path(
        "data/train_generator"
    ),
    out: Annotated[Path, typer.Option(help="Shard folder this stage owns.")] = Path(
        "data/sample_on_generator/shards"
    ),
    report: Annotated[Path, typer.Option(help="Report JSON.")] = Path(
        "data/sample_on_generator/report.json"
    ),
) -> None:
    """Sample N grasps per training object and cloud kind from the generator."""
    with user_errors():
        check_out_dir(out)
        check_out_file(report, "--report")
        sp = load_section(params, "sample_on_generator", SampleParams)
        clouds = load_section(params, "clouds", CloudParams)
        gripper = load_section(params, "gripper", GripperParams).load()
        sim = load_section(params, "sim", SimParams)
        check_inputs(objects=objects, generator=generator)
        rep = run_sampling(
            records=records_of(objects, ("train",)),
            objects_dir=objects,
            generator_dir=generator,
            out_dir=out,
            clouds=clouds,
            gripper=gripper,
            sim=sim,
            p=sp,
        )
        write_json(report, rep)
    typer.echo(f"sample_on_generator: {rep['n_grasps']} grasps on {rep['n_objects']} objects")


if __name__ == "__main__":
    app()
