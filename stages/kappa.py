"""Stage `kappa`: the translation normalisation kappa from the train split's positive grasps."""

from __future__ import annotations

from pathlib import Path

import typer

from opengraspgen.cli import check_inputs, check_outputs, dag_paths, user_errors
from opengraspgen.config import load_section
from opengraspgen.io import write_json
from opengraspgen.labels.kappa import KappaParams, compute_kappa

app = typer.Typer(add_completion=False, help=__doc__)


@app.command()
@dag_paths("kappa")
def main(params: Path, objects: Path, shards: Path, out: Path) -> None:
    """Compute kappa = 1 / mean per-object extent of positive grasp translations."""
    with user_errors():
        check_outputs(files={"out": out})
        kp = load_section(params, "kappa", KappaParams)
        check_inputs(objects=objects, shards=shards)
        result = compute_kappa(objects, shards, kp)
        write_json(out, result)
    typer.echo(f"kappa = {result['kappa']:.4f} from {result['n_objects']} train objects")


if __name__ == "__main__":
    app()
