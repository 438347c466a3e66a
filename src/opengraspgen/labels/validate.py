"""CLI of `opengraspgen.labels.validation` (`make validate-labels`): agreement of our labels with
ACRONYM's FleX labels on one grasp file. The science is in `opengraspgen.labels.validation`."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from opengraspgen.config import ParamsError
from opengraspgen.interop.acronym import AcronymError
from opengraspgen.io import write_json
from opengraspgen.labels.validation import __doc__ as _DOC
from opengraspgen.labels.validation import validate

app = typer.Typer(add_completion=False, help=_DOC)


@app.command()
def main(
    h5: Annotated[Path, typer.Option(help="ACRONYM grasp file (.h5)")],
    meshes: Annotated[
        Path,
        typer.Option(
            help="ACRONYM mesh root (the folder that holds meshes/<Category>/... or <Category>/...)"
        ),
    ],
    out: Annotated[Path, typer.Option(help="report JSON to write")],
    params: Annotated[
        Path, typer.Option(help="params.yaml with sim, gripper and decompose sections")
    ] = Path("params.yaml"),
    limit: Annotated[
        int | None, typer.Option(help="simulate a fixed random subset of this many grasps")
    ] = None,
    subset_seed: Annotated[int, typer.Option(help="seed of that subset")] = 0,
    workers: Annotated[int, typer.Option(help="simulation processes")] = 1,
    parts_cache: Annotated[
        Path | None,
        typer.Option(help="folder caching the convex parts between runs (.npz, data only)"),
    ] = None,
    set_: Annotated[
        list[str] | None,
        typer.Option(
            "--set", help="override a sim key, e.g. --set finger_force_limit=20 (repeatable)"
        ),
    ] = None,
    jitter_mm: Annotated[
        float,
        typer.Option(
            help="also re-label each grasp moved this far (mm) and report label repeatability"
        ),
    ] = 0.0,
    jitter_deg: Annotated[float, typer.Option(help="... and turned this much (degrees)")] = 0.0,
) -> None:
    jitter = (jitter_mm, jitter_deg) if (jitter_mm or jitter_deg) else None
    try:
        report = validate(
            h5, meshes, params, limit, subset_seed, workers, parts_cache, set_, jitter
        )
    except (AcronymError, ParamsError) as e:
        typer.echo(f"error: {e}", err=True)
        raise typer.Exit(2) from None
    write_json(out, report)
    typer.echo(
        f"n={report['n']} accuracy={report['accuracy']:.3f} kappa={report['cohen_kappa']:.3f} "
        f"success={report['success_rate']:.3f} reference={report['reference_success_rate']:.3f} -> {out}"
    )
    if "jitter" in report:
        j = report["jitter"]
        typer.echo(
            f"moved {jitter_mm} mm / {jitter_deg} deg: own labels kept {j['self_agreement']:.3f} "
            f"(kappa {j['self_kappa']:.3f}), accuracy vs FleX {j['accuracy']:.3f}"
        )


if __name__ == "__main__":
    app()
