"""Stage `evaluate_refine`: every grasp `evaluate_sample` generated for one group, corrected
against the cloud it was sampled from (`opengraspgen.deploy.refine`: centred between the pads,
backed off until the open gripper clears the cloud)."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from opengraspgen.cli import check_inputs, check_outputs, dag_paths, user_errors
from opengraspgen.config import load_sections
from opengraspgen.evaluation.evaluate import EvaluateParams, refine_group, step_dir
from opengraspgen.grippers import GripperParams
from opengraspgen.io import write_json
from opengraspgen.pointcloud import CloudParams

app = typer.Typer(add_completion=False, help=__doc__)


@app.command()
@dag_paths("evaluate_refine")
def main(
    params: Path,
    objects: Path,
    offline: Path,
    generator: Path,
    group: Annotated[str, typer.Option(help="test | fit")] = "test",
    grasps: Annotated[
        Path | None, typer.Option(help="Generated shards (default: data/evaluate/GROUP/generated).")
    ] = None,
    out: Annotated[
        Path | None,
        typer.Option(
            help="Shard folder this stage owns (default: data/evaluate/GROUP/refined/generated)."
        ),
    ] = None,
    report: Annotated[
        Path | None,
        typer.Option(help="Report JSON (default: data/evaluate/GROUP/refined/report.json)."),
    ] = None,
) -> None:
    """Refine the group's generated grasps; report the share cleared and the mean moves."""
    with user_errors():
        grasps = grasps or step_dir(group) / "generated"
        out = out or step_dir(group, "refined") / "generated"
        report = report or step_dir(group, "refined") / "report.json"
        check_outputs(folders={"out": out}, files={"report": report})
        P = load_sections(
            params, evaluate=EvaluateParams, clouds=CloudParams, gripper=GripperParams
        )
        check_inputs(objects=objects, offline=offline, generator=generator, grasps=grasps)
        rep = refine_group(
            group,
            grasps_dir=grasps,
            out_dir=out,
            objects_dir=objects,
            offline_dir=offline,
            generator_dir=generator,
            clouds=P.clouds,
            gripper=P.gripper.load(),
            p=P.evaluate,
        )
        write_json(report, rep)
    typer.echo(f"evaluate_refine ({group}): {rep}")


if __name__ == "__main__":
    app()
