"""Where a generator training step's time goes (issue 13: make every CPU-minute count).

Runs `--steps` real training steps of `train_generator` (the same batch draw, model, loss and
optimiser as the stage, on the label stage's shards) and times each phase separately:

- draw: the NumPy batch (object pick, resample, outliers, random rotation, states, noise);
- forward: encoder + denoiser + loss;
- backward, and the optimiser step (clip + AdamW).

It reports the median milliseconds per phase and the steps per second they add up to, for each
torch thread count in `--threads` (0 = all cores), each `--grasps` per object and, with
`--bf16`, also under CPU bf16 autocast (forward and loss in bfloat16, weights and optimiser in
float32): what each would buy before it is built into the stage. `draw_share` is the most a
background thread drawing the next batch could save.

    python -m experiments.train_step --steps 30 --out reports/bench/train_step.json
"""

from __future__ import annotations

import csv
import dataclasses
import statistics
import tempfile
import time
from pathlib import Path
from typing import Annotated

import torch
import typer

from opengraspgen.cli import dag_paths, read_kappa
from opengraspgen.config import load_sections
from opengraspgen.grippers import GripperParams
from opengraspgen.grippers.description import GripperDescription
from opengraspgen.io import write_json
from opengraspgen.learning.dataset import load_objects, split_validation
from opengraspgen.learning.train_generator import (
    TrainGeneratorParams,
    draw_batch,
    lr_at,
    prepare_objects,
    train_generator,
)
from opengraspgen.learning.training import autocast
from opengraspgen.model.checkpoint import load_generator
from opengraspgen.model.generator import GraspGenerator
from opengraspgen.pointcloud import CloudParams

app = typer.Typer(add_completion=False, help=__doc__)


def train_in_scratch(
    p: TrainGeneratorParams,
    objects: Path,
    shards: Path,
    kappa: float,
    gripper: GripperDescription,
    clouds: CloudParams,
) -> tuple[dict, dict, list[dict], GraspGenerator]:
    """Train with the stage's own loop into a temporary folder (the generator benches' runs):
    (metrics, timings, validation rows of val.csv, the checkpoint's model)."""
    with tempfile.TemporaryDirectory() as tmp:
        result, timings = train_generator(
            objects_dir=objects,
            shards_dir=shards,
            kappa=kappa,
            gripper=gripper,
            clouds=clouds,
            p=p,
            out_dir=Path(tmp) / "ckpt",
            plots_dir=Path(tmp) / "plots",
        )
        val_csv = Path(tmp) / "plots" / "val.csv"
        val = []
        if val_csv.is_file():
            with open(val_csv) as f:
                val = [{k: float(v) for k, v in row.items()} for row in csv.DictReader(f)]
        model, _ = load_generator(Path(tmp) / "ckpt")
    return result, timings, val, model


def time_steps(
    model: GraspGenerator,
    tobjs,
    clouds,
    kappa: float,
    p: TrainGeneratorParams,
    steps: int,
    bf16: bool = False,
    warmup: int = 3,
) -> dict[str, float]:
    """Median ms per phase over `steps` training steps (after `warmup` untimed ones)."""
    opt = torch.optim.AdamW(model.parameters(), lr=p.lr, weight_decay=p.weight_decay)
    phases: dict[str, list[float]] = {"draw": [], "forward": [], "backward": [], "optimiser": []}
    model.train()
    for step in range(steps + warmup):
        t0 = time.perf_counter()
        batch = draw_batch(tobjs, clouds, kappa, p, model.num_steps, step, range(p.batch_objects))
        t1 = time.perf_counter()
        with autocast(torch.device("cpu"), "bf16" if bf16 else "float32"):
            loss = model(*batch).float()
        t2 = time.perf_counter()
        opt.zero_grad(set_to_none=True)
        loss.backward()
        t3 = time.perf_counter()
        for g in opt.param_groups:
            g["lr"] = lr_at(step, p)
        if p.grad_clip:  # as training.optimizer_step, with backward timed apart
            torch.nn.utils.clip_grad_norm_(model.parameters(), p.grad_clip)
        opt.step()
        t4 = time.perf_counter()
        if step >= warmup:
            for k, a, b in (("draw", t0, t1), ("forward", t1, t2), ("backward", t2, t3)):
                phases[k].append(b - a)
            phases["optimiser"].append(t4 - t3)
    ms = {k: round(1000 * statistics.median(v), 1) for k, v in phases.items()}
    total = sum(ms.values())
    ms["total"] = round(total, 1)
    ms["steps_per_second"] = round(1000 / total, 3)
    ms["draw_share"] = round(ms["draw"] / total, 3)
    return ms


def top_operators(model, tobjs, clouds, kappa: float, p: TrainGeneratorParams) -> list[str]:
    """torch.profiler's table of the 20 operators with the most self CPU time over 3 steps."""
    from torch.profiler import ProfilerActivity, profile

    time_steps(model, tobjs, clouds, kappa, p, 1, warmup=2)
    with profile(activities=[ProfilerActivity.CPU]) as prof:
        time_steps(model, tobjs, clouds, kappa, p, 3, warmup=0)
    table = prof.key_averages().table(sort_by="self_cpu_time_total", row_limit=20)
    return table.splitlines()


@app.command()
@dag_paths()
def main(
    params: Path,
    objects: Path,
    shards: Path,
    kappa: Path,
    steps: Annotated[int, typer.Option(help="Timed steps per thread count.")] = 30,
    threads: Annotated[str, typer.Option(help="Comma-separated torch thread counts.")] = "0,1",
    grasps: Annotated[
        str, typer.Option(help="Comma-separated grasps per object (default: the params').")
    ] = "",
    bf16: Annotated[bool, typer.Option(help="Also time each setting under bf16 autocast.")] = False,
    profile: Annotated[
        bool, typer.Option(help="Also record the top operators of 3 steps (torch.profiler).")
    ] = False,
    out: Annotated[Path, typer.Option(help="Report JSON.")] = Path("reports/bench/train_step.json"),
) -> None:
    """Profile generator training steps phase by phase and write the report."""
    P = load_sections(
        params, train_generator=TrainGeneratorParams, clouds=CloudParams, gripper=GripperParams
    )
    p, clouds, gripper = P.train_generator, P.clouds, P.gripper.load()
    k = read_kappa(kappa)
    train, _val = split_validation(
        load_objects(objects, {"offline": shards}, ("train",)), p.val_fraction
    )
    t0 = time.perf_counter()
    tobjs = prepare_objects(train, clouds, gripper, p.partial_views, p.seed)
    prep = time.perf_counter() - t0
    report = {
        "batch": f"{p.batch_objects} objects x {p.grasps_per_object} grasps, "
        f"{clouds.num_points} points",
        "rotation": p.model.rotation,
        "seconds_prepare": round(prep, 2),
        "cores": torch.get_num_threads(),
        "runs": {},
    }
    default_threads = torch.get_num_threads()
    net = p.network(gripper.grasp_center, k)
    sizes = [int(g) for g in grasps.split(",")] if grasps else [p.grasps_per_object]
    for n in (int(s) or default_threads for s in threads.split(",")):
        torch.set_num_threads(n)
        for g in sizes:
            for half in (False, True) if bf16 else (False,):
                torch.manual_seed(p.seed)
                q = dataclasses.replace(p, grasps_per_object=g)
                ms = time_steps(GraspGenerator(net), tobjs, clouds, k, q, steps, half)
                key = f"threads {n}, {g} grasps" + (", bf16" if half else "")
                report["runs"][key] = ms
                typer.echo(f"{key}: {ms}")
    torch.set_num_threads(default_threads)
    if profile:
        report["top_operators"] = top_operators(GraspGenerator(net), tobjs, clouds, k, p)
        typer.echo("\n".join(report["top_operators"]))
    write_json(out, report)
    typer.echo(f"-> {out}")


if __name__ == "__main__":
    app()
