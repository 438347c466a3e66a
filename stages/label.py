"""Stage `label`: grasp candidates + their labels -> one Parquet shard per object.

Parallel-jaw grippers: ACRONYM's antipodal candidates, each shaken in MuJoCo. Suction cups
(`kind: suction`): approaches along the surface normal, each given the analytic seal test.

Resumable: kill it and run it again; finished objects are kept (checked by a hash of their
inputs), the rest are labelled, and the result equals an uninterrupted run.
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from opengraspgen.cli import check_inputs, check_outputs, dag_paths, exit_if_all_failed, user_errors
from opengraspgen.config import load_sections
from opengraspgen.grippers import GripperParams
from opengraspgen.io import write_json
from opengraspgen.labels.label import LabelParams, run_label
from opengraspgen.labels.sampler import SamplerParams
from opengraspgen.sim import SimParams

app = typer.Typer(add_completion=False, help=__doc__)


@app.command()
@dag_paths("label")
def main(
    params: Path,
    objects: Path,
    parts: Path,
    out: Path,
    report: Path,
    timings: Path,
    workers: Annotated[
        int | None, typer.Option(help="Override label.workers (0 = all cores).")
    ] = None,
    executor: Annotated[
        str | None, typer.Option(help="Override label.executor: local | ray.")
    ] = None,
) -> None:
    """Label the grasps of every object of the selected splits: sample candidates (antipodal
    for a parallel jaw, along the normal for a suction cup), label each (MuJoCo shake test, or
    the analytic seal test for suction), write one Parquet shard per object.

    Resumable: interrupt it and run it again; finished shards whose inputs are unchanged are
    kept, the rest are (re)labelled, and the result equals an uninterrupted run.
    Example: python -m stages.label --workers 2 --executor ray
    """
    with user_errors():
        check_outputs(folders={"out": out}, files={"report": report, "timings": timings})
        P = load_sections(
            params, gripper=GripperParams, sampler=SamplerParams, sim=SimParams, label=LabelParams
        )
        lp = P.label
        if workers is not None or executor is not None:
            lp = LabelParams(
                lp.seed,
                executor or lp.executor,
                lp.workers if workers is None else workers,
                lp.ray_address,
                lp.splits,
            )
            if lp.executor not in ("local", "ray"):
                raise ValueError(f"--executor must be 'local' or 'ray', got {lp.executor!r}")
            if lp.workers < 0:
                raise ValueError(f"--workers must be >= 0 (0 = all cores), got {lp.workers}")
        check_inputs(objects=objects, parts=parts)
        rep, tim = run_label(
            objects_dir=objects,
            parts_dir=parts,
            out_dir=out,
            gripper=P.gripper.load(),
            sampler=P.sampler,
            sim=P.sim,
            params=lp,
        )
        write_json(report, rep)
        write_json(timings, tim)
    exit_if_all_failed(
        "label", rep["n_objects"], {**rep["objects_failed"], **rep["objects_skipped"]}, report
    )
    typer.echo(
        f"label: {rep['n_objects']} objects, {rep['n_grasps']} grasps, success rate {rep['success_rate']}, "
        f"{len(rep['objects_failed'])} failed, {len(rep['objects_skipped'])} skipped; "
        f"{tim['grasps_per_cpu_second']} grasps per CPU-second"
    )


if __name__ == "__main__":
    app()
