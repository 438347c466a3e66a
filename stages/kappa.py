"""Stage `kappa`: the translation normalisation kappa from the train split's positive grasps."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from opengraspgen.cli import (
    ObjectsOpt,
    ParamsOpt,
    ShardsOpt,
    check_inputs,
    check_out_file,
    user_errors,
)
from opengraspgen.config import load_section
from opengraspgen.io import write_json
from opengraspgen.labels.kappa import KappaParams, compute_kappa

app = typer.Typer(add_completion=False, help=__doc__)


@app.command()
def main(
    params: ParamsOpt = Path("params.yaml"),
    objects: ObjectsOpt = Path("data/objects"),
    shards: ShardsOpt = Path("data/label/shards"),
    out: Annotated[Path, typer.Option(help="kappa metrics JSON this stage writes.")] = Path(
        "reports/kappa/kappa.json"
    ),
) -> None:
    """Compute kappa = 1 / mean per-object extent of positive grasp translations."""
    with user_errors():
        check_out_file(out, "--out")
        kp = load_section(params, "kappa", KappaParams)
        check_inputs(objects=objects, shards=shards)
        result = compute_kappa(objects, shards, kp)
        write_json(out, result)
    typer.echo(f"kappa = {result['kappa']:.4f} from {result['n_objects']} train objects")


if __name__ == "__main__":
    app()
