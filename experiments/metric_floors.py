"""What a perfect generator would score against the labels, per split of all objects (issue 13,
deliver 4): the closing-axis floor, the coverage ceiling and the error floors of
`opengraspgen.labels.floors` (definitions there). `evaluate` reports the same on its own test and
fit objects (`floors/...`).

    python -m experiments.metric_floors --out reports/bench/metric_floors.json
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import numpy as np
import typer

from opengraspgen.cli import dag_paths
from opengraspgen.config import load_section
from opengraspgen.grippers import GripperParams
from opengraspgen.io import write_json
from opengraspgen.labels.floors import floors
from opengraspgen.learning.dataset import load_objects

app = typer.Typer(add_completion=False, help=__doc__)


@app.command()
@dag_paths()
def main(
    objects: Path,
    shards: Path,
    params: Annotated[Path, typer.Option(help="params.yaml (its gripper section).")] = Path(
        "params.yaml"
    ),
    grasps: Annotated[int, typer.Option(help="Grasps the oracle sampler draws per object.")] = 200,
    seed: Annotated[int, typer.Option(help="Seed of the halves and the draws.")] = 0,
    out: Annotated[Path, typer.Option(help="Report JSON.")] = Path(
        "reports/bench/metric_floors.json"
    ),
) -> None:
    """Score the labels against themselves, per split: the floors a perfect generator meets."""
    gripper = load_section(params, "gripper", GripperParams).load()
    tcp = np.asarray(gripper.grasp_center, dtype=np.float64)
    report = {}
    for split in ("train", "test"):
        objs = load_objects(objects, {"offline": shards}, (split,))
        report[split] = floors(objs, tcp, gripper.symmetry, grasps, seed)
        typer.echo(f"{split}: {report[split]}")
    write_json(out, report)
    typer.echo(f"-> {out}")


if __name__ == "__main__":
    app()
