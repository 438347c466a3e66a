"""Stage `resimulate`: label the generator's grasps with the labelling simulator (same code, same
parameters as `label`, checked by hash). Resumable like `label`."""

from __future__ import annotations

from pathlib import Path

import typer

from opengraspgen.cli import check_inputs, check_outputs, dag_paths, exit_if_all_failed, user_errors
from opengraspgen.config import load_sections
from opengraspgen.grippers import GripperParams
from opengraspgen.io import write_json
from opengraspgen.labels.sampler import SamplerParams
from opengraspgen.learning.resimulate import ResimulateParams, run_resimulate
from opengraspgen.sim import SimParams

app = typer.Typer(add_completion=False, help=__doc__)


@app.command()
@dag_paths("resimulate")
def main(
    params: Path,
    objects: Path,
    parts: Path,
    grasps: Path,
    offline: Path,
    out: Path,
    report: Path,
    timings: Path,
) -> None:
    """Shake-test every generated grasp; colliding ones come out as `initial collision`."""
    with user_errors():
        check_outputs(folders={"out": out}, files={"report": report, "timings": timings})
        P = load_sections(
            params,
            resimulate=ResimulateParams,
            gripper=GripperParams,
            sim=SimParams,
            sampler=SamplerParams,
        )
        check_inputs(objects=objects, parts=parts, offline=offline, grasps=grasps)
        rep, tim = run_resimulate(
            in_dir=grasps,
            out_dir=out,
            objects_dir=objects,
            parts_dir=parts,
            offline_dir=offline,
            gripper=P.gripper.load(),
            sim=P.sim,
            spacing=P.sampler.surface_spacing,
            workers=P.resimulate.workers,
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
