"""Stage `decompose`: convex parts (CoACD) for every "ok" object of the objects stage.

Writes `<out>/parts/<id>.npz` and `<out>/report.json` (method, parts, quality per object), both
deterministic, and `--timings` (seconds and cache hits, which vary run to run). Decompositions are
cached in `--cache-dir` by mesh bytes + params, so a rerun only decomposes new or changed meshes.
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from opengraspgen.cli import check_inputs, check_outputs, dag_paths, exit_if_all_failed, user_errors
from opengraspgen.config import load_section
from opengraspgen.io import write_json
from opengraspgen.parts.decompose import DecomposeParams, run_decompose

app = typer.Typer(add_completion=False, help=__doc__)


@app.command()
@dag_paths("decompose")
def main(
    params: Path,
    objects: Path,
    out: Path,
    timings: Path,
    cache_dir: Path,
    progress: Annotated[bool, typer.Option(help="Show a progress bar.")] = True,
) -> None:
    """Decompose every object mesh into convex parts for MuJoCo."""
    with user_errors():
        check_outputs(folders={"out": out, "cache_dir": cache_dir}, files={"timings": timings})
        p = load_section(params, "decompose", DecomposeParams)
        check_inputs(objects=objects)
        report, tim = run_decompose(
            objects_dir=objects, out_dir=out, cache_dir=cache_dir, params=p, progress=progress
        )
        write_json(timings, tim)
    s = report["summary"]
    failed = {e["id"]: e["error"] for e in report["objects"] if e["error"]}
    exit_if_all_failed("decompose", s["n_decomposed"], failed, out / "report.json")
    typer.echo(
        f"decomposed {s['n_decomposed']}/{s['n_objects']} objects (methods {s['methods']}, "
        f"median {s['median_parts']} parts, median hull-volume ratio "
        f"{s['median_hull_volume_ratio']}, {tim['summary']['cache_hits']} cached) -> {out}"
    )
    if s["n_errors"]:
        typer.echo(f"warning: {s['n_errors']} objects failed; see {out / 'report.json'}", err=True)


if __name__ == "__main__":
    app()
