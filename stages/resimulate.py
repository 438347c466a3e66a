"""Stage `resimulate`: label the generator's grasps with the labelling simulator (same code, same
parameters as `label`, checked by hash). Resumable like `label`."""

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
    exit_if_all_failed,
    user_errors,
)
from opengraspgen.config import load_section
from opengraspgen.grippers import GripperParams
from opengraspgen.io import write_json
from opengraspgen.labels.sampler import SamplerParams
from opengraspgen.learning.resimulate import ResimulateParams, run_resimulate
from opengraspgen.sim import SimParams

app = typer.Typer(add_completion=False, help=__doc__)


@app.command()
def main(
    params: ParamsOpt = Path("params.yaml"),
    objects: ObjectsOpt = Path("data/objects"),
    parts: Annotated[Path, typer.Option(help="Output folder of the `decompose` stage.")] = Path(
        "data/decompose"
    ),
    grasps: Annotated[Path, typer.Option(help="Unlabelled shards (`sample_on_generator`).")] = Path(
        "data/sample_on_generator/shards"
    ),
    offline: Annotated[
        Path, typer.Option(help="Offline label shards, for the simulator-hash check.")
    ] = Path("data/label/shards"),
    out: Annotated[Path, typer.Option(help="Shard folder this stage owns.")] = Path(
        "data/resimulate/shards"
    ),
    report: Annotated[Path, typer.Option(help="Report JSON.")] = Path(
        "data/resimulate/report.json"
    ),
    timings: Annotated[Path, typer.Option(help="Throughput JSON (varies run to run).")] = Path(
        "reports/resimulate/timings.json"
    ),
) -> None:
    """Shake-test every generated grasp; colliding ones come out as `initial collision`."""
    with user_errors():
        check_out_dir(out)
        check_out_file(report, "--report")
        check_out_file(timings, "--timings")
        rp = load_section(params, "resimulate", ResimulateParams)
        gripper = load_section(params, "gripper", GripperParams).load()
        sim = load_section(params, "sim", SimParams)
        sampler = load_section(params, "sampler", SamplerParams)
        check_inputs(objects=objects, parts=parts, offline=offline, grasps=grasps)
        rep, tim = run_resimulate(
            in_dir=grasps,
            out_dir=out,
            objects_dir=objects,
            parts_dir=parts,
            offline_dir=offline,
            gripper=gripper,
            sim=sim,
            spacing=sampler.surface_spacing,
            workers=rp.workers,
        )
        write_json(report, rep)
        write_json(timings, tim)
    exit_if_all_failed("resimulate", rep["n_objects"], rep["objects_failed"], report)
    typer.echo(
        f"resimulate: {rep['n_grasps']} grasps, success rate {rep['success_rate']}, "
        f"{len(rep['objects_failed'])} failed"
    )


if __name__ == "__main__":
    app()
