"""`make bench-label-profile`: where a labelling trial's time goes -> reports/bench/label_profile.json.

For `--objects` default YCB objects (the heaviest first: they run their trials longest), the
labeller's own candidates (`--grasps` each) are sampled and shake-tested in this process under
cProfile, and the wall time is split into:
- compile: building the simulator (`ShakeSimulator.__init__`: the MuJoCo model compiled once
  per object, and the hand's free closing recorded once);
- per trial, `mj_step` by the phase that calls it: depenetration, closing (`_close`), and the
  hold + disturbances loop (`_trial`'s own loop); the trial's checks (touch, stability,
  fingers shut, gripping, relative pose); the free-closing skip (`mj_geomDistance`); and the
  Python around them (the rest of `_trial`).
Beside it, per outcome: the share of trials and of simulated steps (a held grasp runs the whole
schedule; a dropped one stops when it is out of touch), so "stop a trial once its outcome is
certain" can be judged by how many steps are spent on trials whose outcome is already decided.
cProfile adds its own overhead to every Python call: the shares, not the absolute seconds,
are the result (the rates are `make bench-label`'s).
"""

from __future__ import annotations

import cProfile
import pstats
import time
from pathlib import Path
from typing import Annotated

import numpy as np
import typer

from opengraspgen.cli import ObjectsOpt, ParamsOpt
from opengraspgen.config import load_sections
from opengraspgen.grippers import GripperParams
from opengraspgen.io import derive_seed, write_json
from opengraspgen.labels.sampler import SamplerParams, sample_antipodal
from opengraspgen.labels.simulate import sim_object
from opengraspgen.objects.manifest import load_object_mesh, read_manifest
from opengraspgen.outcomes import Outcome
from opengraspgen.parts.format import load_parts
from opengraspgen.sim import ShakeSimulator, SimParams

app = typer.Typer(add_completion=False, help=__doc__)

CHECKS = ("_touch", "_unstable", "_fingers_shut", "_gripping", "_relative_pose", "_penetration")


def _split(stats: pstats.Stats) -> dict[str, float]:
    """Seconds per phase from one profile (see the module docstring)."""
    out = {"checks": 0.0, "free_closing_skip": 0.0}
    step_by_caller = {"depenetration": 0.0, "closing": 0.0, "hold_and_disturbances": 0.0}
    trial_total = 0.0
    for (_, _, name), (_, _, tt, ct, callers) in stats.stats.items():
        if name == "_trial":
            trial_total += ct
        elif name in CHECKS:
            out["checks"] += ct
        elif name == "_skip_free_closing":
            out["free_closing_skip"] += ct
        elif "mj_step" in name:
            for (_, _, caller), (_, _, _, c_ct) in callers.items():
                key = {
                    "_depenetrate": "depenetration",
                    "_close": "closing",
                    "_trial": "hold_and_disturbances",
                }.get(caller)
                if key:
                    step_by_caller[key] += c_ct
    out.update({f"mj_step/{k}": v for k, v in step_by_caller.items()})
    out["python_rest_of_trial"] = trial_total - sum(out.values())
    return out


@app.command()
def main(
    params: ParamsOpt = Path("params.yaml"),
    objects: ObjectsOpt = Path("data/objects"),
    parts: Annotated[Path, typer.Option(help="The decompose stage's folder.")] = Path(
        "data/decompose"
    ),
    n_objects: Annotated[
        int, typer.Option("--objects-count", help="YCB objects, heaviest first.")
    ] = 4,
    grasps: Annotated[int, typer.Option(help="Candidates per object.")] = 200,
    out: Annotated[Path, typer.Option(help="Report JSON.")] = Path(
        "reports/bench/label_profile.json"
    ),
) -> None:
    """Profile the labeller's trials on a few YCB objects: time by phase, steps by outcome."""
    P = load_sections(params, gripper=GripperParams, sampler=SamplerParams, sim=SimParams)
    gripper = P.gripper.load()
    recs = sorted(
        (r for r in read_manifest(objects) if r.ok and r.source == "ycb"), key=lambda r: -r.mass
    )[:n_objects]
    phases: dict[str, float] = {}
    steps_by_outcome: dict[str, int] = {}
    trials_by_outcome: dict[str, int] = {}
    wall = 0.0
    for rec in recs:
        mesh = load_object_mesh(objects, rec)
        poses = sample_antipodal(
            mesh, gripper, P.sampler, np.random.default_rng(derive_seed(0, rec.id))
        ).poses[:grasps]
        obj = sim_object(rec, load_parts(parts, rec.id))
        prof = cProfile.Profile()
        t0 = time.perf_counter()
        prof.enable()
        sim = ShakeSimulator(gripper, P.sim, obj)
        prof.disable()
        t_compile = time.perf_counter() - t0
        prof.enable()
        batch = sim.run(poses)
        prof.disable()
        wall += time.perf_counter() - t0
        split = _split(pstats.Stats(prof))
        split["compile"] = t_compile
        for k, v in split.items():
            phases[k] = phases.get(k, 0.0) + v
        for o in Outcome:
            m = batch.outcome == int(o)
            if m.any():
                name = o.name.lower()
                trials_by_outcome[name] = trials_by_outcome.get(name, 0) + int(m.sum())
                steps_by_outcome[name] = steps_by_outcome.get(name, 0) + int(batch.steps[m].sum())
        typer.echo(f"{rec.id} ({rec.mass:.3f} kg): {len(poses)} trials", err=True)
    total = sum(phases.values())
    n_steps = sum(steps_by_outcome.values())
    n_trials = sum(trials_by_outcome.values())
    report = {
        "objects": [r.id for r in recs],
        "grasps_per_object": grasps,
        "wall_s_profiled": round(wall, 2),
        "share": {k: round(v / total, 3) for k, v in sorted(phases.items(), key=lambda kv: -kv[1])},
        "trials_share_by_outcome": {
            k: round(v / n_trials, 3) for k, v in trials_by_outcome.items()
        },
        "steps_share_by_outcome": {k: round(v / n_steps, 3) for k, v in steps_by_outcome.items()},
        "mean_steps_by_outcome": {
            k: round(steps_by_outcome[k] / trials_by_outcome[k], 1) for k in trials_by_outcome
        },
    }
    write_json(out, report)
    typer.echo(report)


if __name__ == "__main__":
    app()
