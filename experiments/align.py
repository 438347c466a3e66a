"""`make bench-align`: does turning the generated grasps onto the cloud's normals make them hold?

Takes the evaluation's generated grasps (`data/evaluate/{test,fit}/generated`, the default DAG's
`evaluate` stage), turns each about its approach axis with `opengraspgen.deploy.align` against the cloud
it was sampled from, and simulates the result with the evaluation's simulator, as two variants
beside the evaluation's own two:

- `raw`: the generated grasps (the evaluation's `...` keys, read from its shards);
- `refined`: centred and backed off (`opengraspgen.deploy.refine`; the evaluation's `refined/...`);
- `aligned`: turned by `align`, nothing else;
- `aligned_refined`: turned, then centred and backed off;
- `filter_then_<variant>`: the grasps the cloud filter keeps on the raw cloud, each corrected
  (as the evaluation's `filter_then_refine/...`).

For each group (the test objects, the fit sample of training objects) and variant it reports
the evaluation's own metrics (`evaluate.set_metrics`: success, top-10 of the on-generator
ranking, coverage, axis errors, and all of them again after the cloud filter), the test YCB
objects apart, and the paired success differences with 95 % bootstrap intervals over the
object x cloud units (the same grasps before and after; `PAIRS`, each filtered variant against
the filter alone among them). Simulation is the cost: about 2 x 6800
grasps, ~4 min on 2 cores.
"""

from __future__ import annotations

import math
import time
from pathlib import Path
from typing import Annotated

import numpy as np
import typer

from experiments.common import EVALUATION, EvaluationDir, evaluation_setup
from opengraspgen.cli import dag_paths, user_errors
from opengraspgen.config import to_dict
from opengraspgen.deploy.align import DEFAULT as ALIGN_DEFAULT
from opengraspgen.deploy.align import AlignParams, align_grasps
from opengraspgen.deploy.refine import refine_grasps
from opengraspgen.evaluation.evaluate import (
    cloud_points,
    filter_then_refine,
    load_units,
    set_metrics,
    unit_cloud,
)
from opengraspgen.io import derive_seed, reset_dir, write_json
from opengraspgen.learning.sample_on_generator import cloud_layout, unsimulated_table
from opengraspgen.metrics import paired_rate_difference
from opengraspgen.shards import (
    SHARD_FILES,
    list_shards,
    object_id_of,
    poses_of,
    read_shard,
    write_shard,
)

app = typer.Typer(add_completion=False, help=__doc__)

NEW_VARIANTS = ("aligned", "aligned_refined")
# paired success differences (a - b) on the same grasps; filter_then_raw is the filter alone
PAIRS = (
    ("aligned", "raw"),
    ("aligned_refined", "refined"),
    ("aligned_refined", "raw"),
    ("filter_then_aligned", "filter_then_raw"),
    ("filter_then_aligned_refined", "filter_then_raw"),
    ("filter_then_refined", "filter_then_raw"),
)
KEYS = (
    "success_rate",
    "collision_share",
    "precision_top10/on_generator",
    "coverage/on_generator",
    "axis/closing_err_median_deg",
    "axis/approach_err_median_deg",
    "filtered/success_rate",
    "filtered/kept_fraction",
    "filtered/precision_top10/on_generator",
)


def write_variant(gen_dir: Path, out_dir: Path, objs: dict, clouds, kappa, gripper, ep, ap, refine):
    """The generated shards of gen_dir turned by `align_grasps` (then refined if `refine`), into
    out_dir (owned); returns the share of grasps turned and the mean antipodal scores."""
    reset_dir(out_dir, "bench.align", SHARD_FILES)
    yaws, before, after, kinds, seconds = [], [], [], [], 0.0
    for path in list_shards(gen_dir):
        oid = object_id_of(path)
        if oid not in objs:
            continue
        table, meta = read_shard(path)
        poses = poses_of(table).copy()
        for kind, rows in cloud_layout(meta):
            pts = cloud_points(unit_cloud(objs[oid], kind, clouds, kappa, ep.seed), kappa)
            t0 = time.perf_counter()
            r = align_grasps(pts, poses[rows], gripper, ap)
            seconds += time.perf_counter() - t0
            poses[rows] = r.poses
            if refine:
                poses[rows] = refine_grasps(pts, poses[rows], gripper, ep.refine).poses
            yaws.append(r.yaw)
            kinds += [kind] * len(r.yaw)
            before.append(r.score_before)
            after.append(r.score_after)
        scores = table.column("score").to_numpy(zero_copy_only=False)
        write_shard(out_dir / path.name, unsimulated_table(oid, poses, scores), meta)
    y, b, a = (np.concatenate(v) for v in (yaws, before, after))
    kinds = np.array(kinds)
    return {
        "turned_fraction": float((y != 0).mean()),
        **{f"{k}/turned_fraction": float((y[kinds == k] != 0).mean()) for k in sorted(set(kinds))},
        "abs_yaw_mean_deg": float(np.rad2deg(np.abs(y)).mean()),
        "score_before_mean": float(np.nanmean(b)),
        "score_after_mean": float(np.nanmean(a)),
        "align_ms_per_200_grasps": 1000 * seconds / len(y) * 200,
    }


def variant_metrics(units: list, discs: dict, kappa, device, ep, gripper, ycb: bool):
    """The evaluation's metrics of one variant's units (`KEYS`, plus success per cloud kind), the
    same for its YCB units when `ycb` (else None), and the cloud filter's keep masks."""
    m, _, _, keep = set_metrics(units, discs, kappa, device, ep, gripper, False)
    out = pick_keys(m)
    for kind in ep.cloud_kinds:  # complete / partial apart: the corrections differ there
        ok = np.concatenate([u.success for u in units if u.kind == kind] or [[]])
        out[f"{kind}/success_rate"] = round(float(ok.mean()), 4)
    ycb_units = [u for u in units if u.source == "ycb"]
    ycb_m = None
    if ycb and ycb_units:
        ycb_m = pick_keys(set_metrics(ycb_units, discs, kappa, device, ep, gripper, False)[0])
    return out, ycb_m, keep


def pick_keys(m: dict) -> dict:
    return {
        k: (round(m[k], 4) if isinstance(m.get(k), float) and math.isfinite(m[k]) else None)
        for k in KEYS
    }


@app.command()
@dag_paths()
def main(
    params: Path,
    objects: Path,
    parts: Path,
    offline: Path,
    generator: Path,
    disc_on_generator: Path,
    evaluation: EvaluationDir = EVALUATION,
    work: Annotated[Path, typer.Option(help="Scratch folder this bench owns.")] = Path(
        "data/bench/align"
    ),
    out: Annotated[Path, typer.Option(help="Report JSON.")] = Path("reports/bench/align.json"),
    max_yaw_deg: Annotated[float, typer.Option(help="Largest turn tried, degrees.")] = float(
        np.rad2deg(ALIGN_DEFAULT.max_yaw)
    ),
    yaw_step_deg: Annotated[float, typer.Option(help="Spacing of the turns, degrees.")] = float(
        np.rad2deg(ALIGN_DEFAULT.yaw_step)
    ),
    contact_band: Annotated[float, typer.Option(help="Contact band depth, m.")] = (
        ALIGN_DEFAULT.contact_band
    ),
    bootstrap: Annotated[int, typer.Option(help="Resamples of the paired intervals.")] = 2000,
) -> None:
    """Simulate the evaluation's generated grasps turned onto the cloud's normals."""
    with user_errors():
        ap = AlignParams(
            max_yaw=float(np.deg2rad(max_yaw_deg)),
            yaw_step=float(np.deg2rad(yaw_step_deg)),
            contact_band=contact_band,
            k_normals=ALIGN_DEFAULT.k_normals,
            min_points_between=ALIGN_DEFAULT.min_points_between,
        )
        ap.validate()
        S = evaluation_setup(params, objects, parts, offline, generator, disc_on_generator)
        ep, clouds, gripper, kappa, discs = S.ep, S.clouds, S.gripper, S.kappa, S.discs
        device, simulation, test, fit = S.device, S.simulation, S.groups["test"], S.groups["fit"]
        report: dict = {"align": {k: float(v) for k, v in to_dict(ap).items()}, "groups": {}}
        for group, objs in (("test", test), ("fit", fit)):
            if not objs:
                continue
            base = evaluation / group
            if not list_shards(base / "simulated"):
                raise ValueError(f"{base}/simulated: no simulated shards; run `dvc repro evaluate`")
            g: dict = {"align": {}, "metrics": {}, "ycb": {}, "paired_success": {}}
            for variant in NEW_VARIANTS:
                vdir = work / group / variant
                g["align"][variant] = write_variant(
                    base / "generated",
                    vdir / "generated",
                    objs,
                    clouds,
                    kappa,
                    gripper,
                    ep,
                    ap,
                    refine=variant == "aligned_refined",
                )
                simulation.run(
                    vdir / "generated", vdir / "simulated", f"simulate {group} grasps ({variant})"
                )
            dirs = {
                "raw": base / "simulated",
                "refined": base / "refined" / "simulated",
                **{v: work / group / v / "simulated" for v in NEW_VARIANTS},
            }
            units = {v: load_units(d, objs, clouds, kappa, ep.seed) for v, d in dirs.items()}
            keeps = {}
            for v, us in list(units.items()):
                g["metrics"][v], ycb, keeps[v] = variant_metrics(
                    us, discs, kappa, device, ep, gripper, ycb=group == "test"
                )
                if ycb is not None:
                    g["ycb"][v] = ycb
            # the filter's decision on the raw grasps, then each kept grasp corrected; the kept
            # grasps as generated ("filter_then_raw", the evaluation's filtered/...) are the baseline
            # of the paired differences
            units["filter_then_raw"] = filter_then_refine(units["raw"], units["raw"], keeps["raw"])[
                0
            ]
            for v in ("refined", *NEW_VARIANTS):
                kept, frac = filter_then_refine(units["raw"], units[v], keeps["raw"])
                units[f"filter_then_{v}"] = kept
                m = set_metrics(kept, discs, kappa, device, ep, gripper, False, filtered=False)[0]
                g["metrics"][f"filter_then_{v}"] = {**pick_keys(m), "kept_fraction": round(frac, 4)}
            for a, b in PAIRS:
                g["paired_success"][f"{a}-{b}"] = paired_rate_difference(
                    [u.success for u in units[a]],
                    [u.success for u in units[b]],
                    bootstrap,
                    derive_seed(ep.seed, "bench.align", a, b),
                )
            report["groups"][group] = g
        write_json(out, report)
    for group, g in report["groups"].items():
        row = " / ".join(f"{v} {m['success_rate']}" for v, m in g["metrics"].items())
        typer.echo(f"{group}: success {row}")
        for k, d in g["paired_success"].items():
            typer.echo(f"  {k}: {d['estimate']:+.4f} [{d['low']:+.4f}, {d['high']:+.4f}]")
    typer.echo(f"-> {out}")


if __name__ == "__main__":
    app()
