"""Stage `evaluate`: generate, score and simulate grasps on the held-out test objects; precision-
coverage curves and AUC for the on-generator discriminator, the offline one and no discriminator."""

from __future__ import annotations

from pathlib import Path

import typer

from opengraspgen.cli import check_outputs, dag_paths, user_errors
from opengraspgen.evaluation.evaluate import load_evaluation_params, run_evaluate
from opengraspgen.io import replace_dir, write_json
from opengraspgen.model.checkpoint import verify_checkpoint

app = typer.Typer(add_completion=False, help=__doc__)


@app.command()
@dag_paths("evaluate")
def main(
    params: Path,
    objects: Path,
    parts: Path,
    offline: Path,
    generator: Path,
    disc_on_generator: Path,
    disc_offline: Path,
    work: Path,
    metrics: Path,
    curves: Path,
) -> None:
    """Evaluate the trained models on the test split, in simulation."""
    with user_errors():
        check_outputs(folders={"work": work, "curves": curves}, files={"metrics": metrics})
        for ckpt, kind in (
            (generator, "generator"),
            (disc_on_generator, "discriminator"),
            (disc_offline, "discriminator"),
        ):
            verify_checkpoint(ckpt, kind)  # before the hour of sampling and simulating, not after
        P = load_evaluation_params(params)
        m, points, report = run_evaluate(
            objects_dir=objects,
            parts_dir=parts,
            offline_dir=offline,
            generator_dir=generator,
            disc_dirs={"on_generator": disc_on_generator, "offline": disc_offline},
            work_dir=work,
            clouds=P.clouds,
            gripper=P.gripper.load(),
            sim=P.sim,
            spacing=P.sampler.surface_spacing,
            p=P.evaluate,
        )
        write_json(metrics, m)
        with replace_dir(curves, "evaluate", ("*.json",)) as staging:
            for name in sorted({pt["ranking"] for pt in points}):
                write_json(staging / f"{name}.json", [pt for pt in points if pt["ranking"] == name])
        write_json(work / "report.json", report)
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
