"""Stage `evaluate` (the evaluation's last step): rank and score the grasps that `evaluate_sample`
generated, `evaluate_refine` corrected and `evaluate_simulate` shake-tested, on the held-out test
objects: precision-coverage curves and AUC for the on-generator discriminator, the offline one and
no discriminator (docs/design.md §14)."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from opengraspgen.cli import check_inputs, check_outputs, dag_paths, user_errors
from opengraspgen.config import load_sections
from opengraspgen.evaluation.evaluate import WORK, EvaluateParams, score_evaluation
from opengraspgen.grippers import GripperParams
from opengraspgen.io import replace_dir, write_json
from opengraspgen.model.checkpoint import verify_checkpoint
from opengraspgen.pointcloud import CloudParams

app = typer.Typer(add_completion=False, help=__doc__)


@app.command()
@dag_paths("evaluate")
def main(
    params: Path,
    objects: Path,
    offline: Path,
    generator: Path,
    disc_on_generator: Path,
    disc_offline: Path,
    metrics: Path,
    curves: Path,
    evaluation: Annotated[
        Path,
        typer.Option(
            help="The evaluation's folder: the shards and reports of evaluate_sample, "
            "evaluate_refine and evaluate_simulate."
        ),
    ] = WORK,
    report: Annotated[
        Path, typer.Option(help="Report JSON: the objects and units scored, the steps' reports.")
    ] = WORK / "report.json",
) -> None:
    """Score the simulated grasps of the evaluation's earlier stages on the test split (and the
    training sample): curves, AUCs with intervals, and the rest of reports/evaluate/metrics.json."""
    with user_errors():
        check_outputs(folders={"curves": curves}, files={"metrics": metrics, "report": report})
        for ckpt, kind in (
            (generator, "generator"),
            (disc_on_generator, "discriminator"),
            (disc_offline, "discriminator"),
        ):
            verify_checkpoint(ckpt, kind)  # before any scoring, not after
        P = load_sections(
            params, evaluate=EvaluateParams, clouds=CloudParams, gripper=GripperParams
        )
        check_inputs(objects=objects, offline=offline, evaluation=evaluation)
        m, points, rep = score_evaluation(
            objects_dir=objects,
            offline_dir=offline,
            generator_dir=generator,
            disc_dirs={"on_generator": disc_on_generator, "offline": disc_offline},
            work_dir=evaluation,
            clouds=P.clouds,
            gripper=P.gripper.load(),
            p=P.evaluate,
        )
        write_json(metrics, m)
        with replace_dir(curves, "evaluate", ("*.json",)) as staging:
            for name in sorted({pt["ranking"] for pt in points}):
                write_json(staging / f"{name}.json", [pt for pt in points if pt["ranking"] == name])
        write_json(report, rep)
    typer.echo(
        "evaluate: AUC on_generator {a} / offline {b} / no_discriminator {c}; top-10 precision {d}".format(
            a=m.get("auc/on_generator"),
            b=m.get("auc/offline"),
            c=m.get("auc/no_discriminator"),
            d=m.get("precision_top10/on_generator"),
        )
    )


if __name__ == "__main__":
    app()
