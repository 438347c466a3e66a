"""`make bench-coverage`: where the generator's coverage goes (issue 13's 0.2 bar).

The evaluation's coverage (`metrics`, docs/design.md §14) is the share of an object's positives
that have a generated grasp whose **gripper base** lies within 1 cm of theirs. The base sits
|tcp| = 10 cm behind the grasp centre (TCP) along the approach axis, so two grasps with the same
TCP are 1 cm apart at the base once their approach axes differ by 2 asin(r / 2|tcp|) = 5.7°.
The labels hold each contact pair at rolls 360° / `sampler.n_rolls` = 30° apart about its
closing axis. A grasp that closes on the right two contacts covers a positive only if its roll
is within 5.7° of one the labeller happened to try.

For the test objects and the evaluation's sample of training objects (`fit`) this bench draws
`--grasps` grasps per cloud from the default generator (the evaluation's seeds, clouds and noise
scale; a draw of `--grasps` is not the evaluation's draw of 200, but the same distribution), and
scores their first n for each n of `--counts` (nested subsets):

- `coverage`: the evaluation's coverage (bases within 1 cm), mean over object x cloud units;
- `coverage_tcp`: the same with the TCPs within 1 cm (where the jaws close, any roll);
- `near_share` / `near_tcp_share`: the share of the grasps within 1 cm of any positive, at the
  base / at the TCP; `near_given_tcp`: among the grasps whose TCP is near, the share whose base
  is near too (what the roll costs).

The **oracle** is `label_floors`' perfect generator: n positives drawn without replacement from
a random half of each object's contact pairs, scored against the other half (at n = 200 the
distribution of the evaluation's `floors/oracle_sampler/coverage`). A half holds about half an
object's positives (`oracle_half_median`); a count above that scores all of it. A generator
whose coverage grows in proportion to n does not spend its grasps on places it already covers:
its limit is how many of them land near a positive at all.

Needs the default DAG's objects, labels and generator (`dvc repro train_generator`); ~2 min.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Annotated

import numpy as np
import torch
import typer
from tqdm import tqdm

from opengraspgen import metrics
from opengraspgen.cli import dag_paths, user_errors
from opengraspgen.config import load_sections
from opengraspgen.distributed import resolve_device
from opengraspgen.evaluation.evaluate import EvaluateParams, fit_sample
from opengraspgen.grippers import GripperParams
from opengraspgen.io import derive_seed, write_json
from opengraspgen.labels.floors import contact_pairs
from opengraspgen.labels.sampler import SamplerParams
from opengraspgen.learning.dataset import load_objects
from opengraspgen.learning.sample_on_generator import cloud_layout, sample_object
from opengraspgen.model.checkpoint import load_generator
from opengraspgen.pointcloud import CloudParams

app = typer.Typer(add_completion=False, help=__doc__)

KEYS = ("coverage", "coverage_tcp", "near_share", "near_tcp_share", "near_given_tcp")


def at_tcps(poses: np.ndarray, tcp: np.ndarray) -> np.ndarray:
    """The poses moved to their TCPs (same rotations): coverage on them is coverage at the TCP."""
    out = poses.copy()
    out[:, :3, 3] = metrics.tcp_points(poses, tcp)
    return out


def coverage_profile(
    gen: np.ndarray, gt: np.ndarray, tcp: np.ndarray, counts: list[int], radius: float = 0.01
) -> dict[int, dict[str, float]]:
    """{n: the module doc's five numbers} for the first n grasps of gen (G, 4, 4) against the
    positives gt (P, 4, 4); a count above G scores all G. NaN shares when nothing is near."""
    base = metrics.coverage_matrix(gen, gt, radius)  # (G, P) bases within radius
    at_tcp = metrics.coverage_matrix(at_tcps(gen, tcp), at_tcps(gt, tcp), radius)  # TCPs within
    out = {}
    for n in counts:
        b, t = base[:n], at_tcp[:n]  # a slice past G is all of them
        near, near_tcp = b.any(1), t.any(1)
        out[n] = {
            "coverage": float(b.any(0).mean()),
            "coverage_tcp": float(t.any(0).mean()),
            "near_share": float(near.mean()),
            "near_tcp_share": float(near_tcp.mean()),
            "near_given_tcp": float(near[near_tcp].mean()) if near_tcp.any() else math.nan,
        }
    return out


def oracle_grasps(gt: np.ndarray, tcp: np.ndarray, rng: np.random.Generator):
    """(the positives of a random half A of the contact pairs in random order, the positives of
    the other half B), the halves of `label_floors.oracle_draw`; None when a half is empty. The
    first n of A are n grasps drawn without replacement; A holds about half the positives, so
    counts above its size score all of A."""
    labels = contact_pairs(gt, tcp)
    in_a = rng.random(labels.max() + 1) < 0.5
    a, b = np.flatnonzero(in_a[labels]), np.flatnonzero(~in_a[labels])
    if len(a) == 0 or len(b) == 0:
        return None
    return gt[rng.permutation(a)], gt[b]


def mean_profiles(profiles: list[dict[int, dict[str, float]]]) -> dict[str, dict]:
    """Mean over units of each count's numbers, keyed by str(count); NaN shares (nothing near)
    are skipped, and a number that is NaN in every unit is None."""

    def mean(values: list[float]) -> float | None:
        v = [x for x in values if not math.isnan(x)]
        return round(float(np.mean(v)), 4) if v else None

    counts = sorted({n for p in profiles for n in p})
    return {str(n): {k: mean([p[n][k] for p in profiles]) for k in KEYS} for n in counts}


@app.command()
@dag_paths()
def main(
    params: Path,
    objects: Path,
    offline: Path,
    generator: Path,
    grasps: Annotated[int, typer.Option(help="Grasps drawn per cloud.")] = 800,
    counts: Annotated[
        str, typer.Option(help="Comma-separated numbers of grasps to score (first n of a draw).")
    ] = "100,200,400,800",
    out: Annotated[Path, typer.Option(help="Report JSON.")] = Path("reports/bench/coverage.json"),
) -> None:
    """Score coverage against the number of grasps, at the base and at the TCP, with the oracle."""
    with user_errors():
        P = load_sections(
            params,
            evaluate=EvaluateParams,
            clouds=CloudParams,
            gripper=GripperParams,
            sampler=SamplerParams,
        )
        ep, clouds, gripper, n_rolls = P.evaluate, P.clouds, P.gripper.load(), P.sampler.n_rolls
        ns = sorted({int(c) for c in counts.split(",") if c.strip()})
        if not ns or ns[0] < 1 or ns[-1] > grasps:
            raise ValueError(f"--counts must lie in [1, --grasps = {grasps}], got {counts!r}")
        if ep.threads:
            torch.set_num_threads(ep.threads)
        device = resolve_device(ep.device)
        model, cfg = load_generator(generator, device)
        tcp = np.asarray(gripper.grasp_center, dtype=np.float64)
        groups = {
            "test": load_objects(objects, {"offline": offline}, ("test",)),
            "fit": fit_sample(objects, offline, generator, ep.fit_objects, ep.seed),
        }
        report: dict = {
            "grasps": grasps,
            "noise_scale": ep.noise_scale,
            "radius_m": ep.trans_radius,
            "roll_spacing_deg": 360.0 / n_rolls,
            "approach_tolerance_deg": round(
                math.degrees(2 * math.asin(ep.trans_radius / (2 * float(np.linalg.norm(tcp))))), 2
            ),
            "groups": {},
        }
        kinds = tuple(ep.cloud_kinds)
        for name, objs in groups.items():
            gen_units, oracle_units, halves = [], [], []
            for o in tqdm(objs, desc=f"coverage ({name})", unit="obj"):
                gt = o.positives()
                if len(gt) == 0:
                    continue
                seed = derive_seed(ep.seed, o.id)  # the evaluation's seed of this object
                poses, _, layout = sample_object(
                    model, o.mesh, clouds, cfg.kappa, grasps, kinds, seed, 1, device, ep.noise_scale
                )
                for _, rows in cloud_layout({"clouds": ";".join(layout)}):
                    gen_units.append(coverage_profile(poses[rows], gt, tcp, ns, ep.trans_radius))
                rng = np.random.default_rng(derive_seed(ep.seed, "floor", o.id))  # floors' draw
                drawn = oracle_grasps(gt, tcp, rng)
                if drawn is not None:
                    halves.append(len(drawn[0]))
                    oracle_units.append(coverage_profile(*drawn, tcp, ns, ep.trans_radius))
            report["groups"][name] = {
                "units": len(gen_units),
                "generator": mean_profiles(gen_units),
                "oracle": mean_profiles(oracle_units),
                "oracle_half_median": float(np.median(halves)) if halves else None,
            }
    write_json(out, report)
    for name, g in report["groups"].items():
        for who in ("generator", "oracle"):
            for n, m in g[who].items():
                typer.echo(f"{name} {who} n={n}: " + ", ".join(f"{k} {v}" for k, v in m.items()))
    typer.echo(f"-> {out}")


if __name__ == "__main__":
    app()
