"""`make bench-generator-screen`: a generator lever screened in ~20 minutes instead of a whole
`dvc repro` (issue 29: "screen levers at a cost that allows several a day").

Each arm is the params' `train_generator` section with some keys overridden (`--arm
'local=model.local_geometry.points=64'`; the first arm is the params as they are). Per arm:

1. the generator is trained with the stage's own `train_generator`, for `--steps` steps (the
   learning-rate schedule compressed to them), into `<work>/<arm>/generator`;
2. the evaluation's grasps are drawn from it (`sample_on_generator.run_sampling` with the
   evaluate section's seeds, clouds, counts and noise scale) on the test objects and the fit
   sample of training objects;
3. they are simulated with the evaluation's simulator and scored with its metrics
   (`evaluate.set_metrics`; the ranking and the filtered top-10 use the DAG's on-generator
   discriminator, the same for every arm, so only the generator differs).

An arm may also set `sample_steps=S` (default: the evaluate section's): its grasps are drawn
in at most S reverse steps, the trained
T timesteps evenly spaced (`NoiseSchedule.respaced`). Arms with the same training keys share one
trained generator (`--arm t50=model.translation_schedule.num_steps=50,... --arm
t50s10=<the same>,sample_steps=10`).

Every arm after the first is compared with it, paired by unit (object x cloud kind): raw success
the collision share and the filtered top-10 (the hand-over), with 95 % bootstrap intervals. A trained and simulated arm is kept in
`<work>`, so a rerun (or an interrupted screen) reuses it; delete its folder to redo it.

Needs the default DAG up to the discriminators (`dvc repro train_discriminator_on_generator`).
At 2000 steps an arm costs ~20 min on 2 cores (18 min training, 2 min sampling and simulation).
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path
from typing import Annotated

import numpy as np
import typer

from experiments.align import variant_metrics
from experiments.common import evaluation_setup, paired, sample_and_simulate, top_k
from opengraspgen.cli import dag_paths, read_kappa, user_errors
from opengraspgen.config import ParamsError, from_dict, load_yaml, read_params
from opengraspgen.evaluation.evaluate import load_units, set_metrics
from opengraspgen.io import derive_seed, write_json
from opengraspgen.learning import train_generator as tg
from opengraspgen.learning.sample_on_generator import SampleParams
from opengraspgen.metrics import paired_rate_difference
from opengraspgen.outcomes import Outcome
from opengraspgen.pipeline.overrides import deep_merge

app = typer.Typer(add_completion=False, help=__doc__)
SAMPLE_STEPS = "sample_steps"  # an arm key that is not train_generator's: its reverse steps


def parse_arm(spec: str) -> tuple[str, dict]:
    """'name=key.path=value,key.path=value' -> (name, nested override of train_generator)."""
    name, _, rest = spec.partition("=")
    if not name or not name.replace("_", "").replace("-", "").isalnum():
        raise typer.BadParameter(f"arm {spec!r}: start with a name of letters, digits, - or _")
    over: dict = {}
    for item in filter(None, (s.strip() for s in rest.split(","))):
        key, eq, value = item.partition("=")
        if not eq:
            raise typer.BadParameter(f"arm {name}: {item!r} is not key=value")
        node = over
        *parents, leaf = key.split(".")
        for k in parents:
            node = node.setdefault(k, {})
        node[leaf] = load_yaml(value)
    return name, over


def arm_params(params: Path, over: dict, steps: int) -> tg.TrainGeneratorParams:
    """The train_generator section with `over` merged in, trained for `steps` (validated once,
    at the end; warm-up capped at a tenth of the steps)."""
    raw = read_params(params)["train_generator"]
    try:
        raw = deep_merge(raw, over, "train_generator")
    except KeyError as e:
        raise ParamsError(str(e.args[0])) from None
    p = from_dict(tg.TrainGeneratorParams, raw, "train_generator (screen arm)")
    return dataclasses.replace(
        p, steps=steps, val_every=steps, warmup_steps=min(p.warmup_steps, steps // 10)
    )


def filtered_top10(units, S, ep) -> np.ndarray:
    """Per unit, the success of the on-generator discriminator's top 10 of the grasps the cloud
    filter keeps (NaN where it keeps none): the evaluation's `filtered/precision_top10`."""
    _, _, rankings, keeps = set_metrics(units, S.discs, S.kappa, S.device, ep, S.gripper, False)
    return np.array(
        [
            top_k(u.success, s, k)
            for u, s, k in zip(units, rankings["on_generator"], keeps, strict=True)
        ]
    )


def collided(units) -> list[np.ndarray]:
    """Per unit, which grasps start with the open gripper in the object."""
    return [u.outcome == int(Outcome.INITIAL_COLLISION) for u in units]


@app.command()
@dag_paths()
def main(
    params: Path,
    objects: Path,
    parts: Path,
    offline: Path,
    kappa: Path,
    generator: Path,
    disc_on_generator: Path,
    arm: Annotated[
        list[str],
        typer.Option(
            help="An arm: 'name=key=value,key=value' with train_generator keys (dotted, e.g. "
            "model.hidden=768). Repeat it; the first arm ('base=' for the params as they are) "
            "is what the others are compared with."
        ),
    ] = ["base="],  # noqa: B006 (typer's list default)
    steps: Annotated[int, typer.Option(help="Optimiser steps of every arm.")] = 2000,
    work: Annotated[Path, typer.Option(help="Scratch folder this bench owns.")] = Path(
        "data/bench/generator_screen"
    ),
    out: Annotated[Path, typer.Option(help="Report JSON.")] = Path(
        "reports/bench/generator_screen.json"
    ),
    bootstrap: Annotated[int, typer.Option(help="Resamples of the intervals.")] = 2000,
) -> None:
    """Train each arm's generator for --steps and simulate the evaluation's grasps from it."""
    with user_errors():
        arms = [parse_arm(a) for a in arm]
        if len({n for n, _ in arms}) != len(arms):
            raise typer.BadParameter("arm names must differ", param_hint="--arm")
        S = evaluation_setup(params, objects, parts, offline, generator, disc_on_generator)
        ep, k = S.ep, read_kappa(kappa)
        sample = SampleParams(
            ep.seed,
            ep.grasps_per_cloud,
            ep.cloud_kinds,
            ep.score_draws,
            ep.threads,
            ep.device,
            ep.noise_scale,
            ep.sample_steps,
        )
        report: dict = {"steps": steps, "arms": {}, "groups": {}}
        units: dict[str, dict[str, list]] = {"test": {}, "fit": {}}
        trained: dict[str, Path] = {}  # training overrides (JSON) -> the arm folder that has them
        for name, over in arms:
            arm_sample = dataclasses.replace(
                sample, sample_steps=int(over.pop(SAMPLE_STEPS, sample.sample_steps))
            )
            p = arm_params(params, over, steps)
            adir = work / name
            key = json.dumps(over, sort_keys=True)
            tdir = trained.setdefault(key, adir)  # an earlier arm trained the same: share it
            ckpt = tdir / "generator"
            meta = tdir / "arm.json"
            if not (meta.is_file() and json.loads(meta.read_text())["overrides"] == over):
                result, timings = tg.train_generator(
                    objects_dir=objects,
                    shards_dir=offline,
                    kappa=k,
                    gripper=S.gripper,
                    clouds=S.clouds,
                    p=p,
                    out_dir=ckpt,
                    plots_dir=adir / "plots",
                )
                write_json(meta, {"overrides": over, "metrics": result, "timings": timings})
            report["arms"][name] = {
                **json.loads(meta.read_text()),
                SAMPLE_STEPS: arm_sample.sample_steps,
            }
            for group in ("test", "fit"):
                objs = S.groups[group]
                gdir = adir / group
                done = gdir / "simulated.done"  # written once its grasps are all simulated
                if not (
                    done.is_file()
                    and json.loads(done.read_text()).get(SAMPLE_STEPS, 0) == arm_sample.sample_steps
                ):
                    sample_and_simulate(
                        S, objs, objects, ckpt, gdir, arm_sample, f"simulate {name}: {group} grasps"
                    )
                    write_json(
                        done, {"arm": name, "group": group, SAMPLE_STEPS: arm_sample.sample_steps}
                    )
                units[group][name] = load_units(
                    gdir / "simulated", objs, S.clouds, S.kappa, ep.seed
                )
        first = arms[0][0]
        for group, by_arm in units.items():
            g: dict = {"metrics": {}, "ycb": {}, "minus_" + first: {}}
            for name, us in by_arm.items():
                g["metrics"][name], ycb, _ = variant_metrics(
                    us, S.discs, S.kappa, S.device, ep, S.gripper, ycb=group == "test"
                )
                if ycb is not None:
                    g["ycb"][name] = ycb
                if name != first:
                    seed = derive_seed(ep.seed, "bench.generator_screen", name)
                    base = by_arm[first]
                    g["minus_" + first][name] = {
                        "success_rate": paired_rate_difference(
                            [u.success for u in us], [u.success for u in base], bootstrap, seed
                        ),
                        "collision_share": paired_rate_difference(
                            collided(us), collided(base), bootstrap, seed
                        ),
                        "filtered/precision_top10": paired(
                            filtered_top10(us, S, ep), filtered_top10(base, S, ep), bootstrap, seed
                        ),
                    }
            report["groups"][group] = g
        write_json(out, report)
    for group, g in report["groups"].items():
        for name, m in g["metrics"].items():
            d = g["minus_" + first].get(name, {})
            diff = lambda k, d=d: (
                f" ({d[k]['estimate']:+.4f} [{d[k]['low']:+.4f}, {d[k]['high']:+.4f}])"
                if k in d
                else ""
            )
            typer.echo(
                f"{group} {name}: success {m['success_rate']}{diff('success_rate')}, collisions "
                f"{m['collision_share']}{diff('collision_share')}, coverage "
                f"{m['coverage/on_generator']}, filtered top-10 "
                f"{m['filtered/precision_top10/on_generator']}{diff('filtered/precision_top10')}, "
                f"closing {m['axis/closing_err_median_deg']}"
            )
    typer.echo(f"-> {out}")


if __name__ == "__main__":
    app()
