"""bf16 autocast against float32 for the generator, at the same wall time (issue 13's levers).

Trains the params' generator twice on the label stage's shards with `train_generator` itself:
with `precision: float32` for `--steps` steps, and with `precision: bf16` (forward and loss under
bf16 autocast; weights, gradients and AdamW in float32) for the float32 run's training seconds
times the bf16 step rate of a 60-step probe run. The probe's rate includes its validation passes,
so bf16 gets somewhat less wall time than float32, not more. Each run has its own full cosine
schedule. Reports both runs' validation curves (the stage's val.csv: translation / rotation error
to the nearest positive, coverage; with EMA also the raw weights') and timings.

    python -m experiments.train_precision --steps 1500 --out reports/bench/train_precision.json
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Annotated

import typer

from experiments.train_step import train_in_scratch
from opengraspgen.cli import dag_paths, read_kappa
from opengraspgen.config import load_section, load_sections
from opengraspgen.grippers import GripperParams
from opengraspgen.io import write_json
from opengraspgen.learning import train_generator as tg
from opengraspgen.pointcloud import CloudParams

app = typer.Typer(add_completion=False, help=__doc__)


def train(params: Path, objects: Path, shards: Path, kappa: float, steps: int, bf16: bool) -> dict:
    p = load_section(params, "train_generator", tg.TrainGeneratorParams)
    p = dataclasses.replace(
        p, steps=steps, val_every=max(1, steps // 3), precision="bf16" if bf16 else "float32"
    )
    P = load_sections(params, clouds=CloudParams, gripper=GripperParams)
    clouds, gripper = P.clouds, P.gripper.load()
    result, timings, val, _ = train_in_scratch(p, objects, shards, kappa, gripper, clouds)
    return {"steps": steps, "bf16": bf16, "result": result, "timings": timings, "val": val}


@app.command()
@dag_paths()
def main(
    params: Path,
    objects: Path,
    shards: Path,
    kappa: Path,
    steps: Annotated[int, typer.Option(help="float32 steps; bf16 gets the same wall time.")] = 1500,
    out: Annotated[Path, typer.Option(help="Report JSON.")] = Path(
        "reports/bench/train_precision.json"
    ),
) -> None:
    """Train float32 for --steps, then bf16 for the same wall time; write both curves."""
    k = read_kappa(kappa)
    fp32 = train(params, objects, shards, k, steps, False)
    seconds = fp32["timings"]["seconds_train"]
    probe = train(params, objects, shards, k, 60, True)  # the bf16 step rate on this machine
    rate = probe["timings"]["steps_per_second"]
    bf16 = train(params, objects, shards, k, int(seconds * rate), True)
    report = {"float32": fp32, "bf16": bf16, "bf16_probe_steps_per_second": rate}
    write_json(out, report)
    for name, r in (("float32", fp32), ("bf16", bf16)):
        typer.echo(
            f"{name}: {r['steps']} steps in {r['timings']['seconds_train']:.0f} s -> {r['result']}"
        )
    typer.echo(f"-> {out}")


if __name__ == "__main__":
    app()
