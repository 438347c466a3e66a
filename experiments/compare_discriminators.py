"""`python -m experiments.compare_discriminators --other DIR`: a discriminator-side lever, paired
on the evaluation's own grasps -> reports/bench/compare_discriminators.json.

A lever that changes only how the discriminator is trained (its data, its mix, its sampler)
leaves the generator and so the evaluation's generated and simulated grasps as they are. Both
discriminators then rank the same grasps of the same units, and the difference of their
top-10 success is paired unit by unit: the generator's seed spread, which swamps a retraining
lever (`make bench-seeds`), does not enter. What is left is the lever and the discriminator's
own training noise; train the workspace's discriminator again on another seed (`--other` of
that run) to see the size of the latter.

On the test group of `data/evaluate` (run `dvc repro evaluate` first): per unit, the top-10
success of the grasps each discriminator ranks first, before and after the cloud filter, and
the AUC of each one's precision-coverage curve; the paired difference (other - workspace) of
the mean top-10 success over the units with its 95 % bootstrap interval. ~1 min on 2 cores.
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import numpy as np
import typer

from experiments.common import EVALUATION, EvaluationDir, evaluation_setup, paired, top_k
from opengraspgen.cli import dag_paths, user_errors
from opengraspgen.evaluation.evaluate import load_units, set_metrics
from opengraspgen.io import write_json
from opengraspgen.model.discriminator import load_discriminator

app = typer.Typer(add_completion=False, help=__doc__)
# rank_units ranks with two discriminators named so: the workspace's, then --other
WORKSPACE, OTHER = "on_generator", "offline"


@app.command()
@dag_paths()
def main(
    other: Annotated[Path, typer.Option(help="The discriminator checkpoint folder to compare.")],
    *,
    params: Path,
    objects: Path,
    parts: Path,
    offline: Path,
    generator: Path,
    disc_on_generator: Path,
    evaluation: EvaluationDir = EVALUATION,
    out: Annotated[Path, typer.Option(help="Report JSON.")] = Path(
        "reports/bench/compare_discriminators.json"
    ),
) -> None:
    """Rank the evaluation's test grasps with both discriminators; the paired difference."""
    with user_errors():
        S = evaluation_setup(params, objects, parts, offline, generator, disc_on_generator)
        ep = S.ep
        units = load_units(
            evaluation / "test" / "simulated", S.groups["test"], S.clouds, S.kappa, ep.seed
        )
        if not units:
            raise ValueError(f"{evaluation}/test/simulated: no units; run `dvc repro evaluate`")
        discs = {WORKSPACE: S.discs["on_generator"], OTHER: load_discriminator(other, S.device)}
        if abs(discs[OTHER][1].kappa - S.kappa) > 1e-9:
            raise ValueError(f"{other}: trained with another kappa than {disc_on_generator}")
        m, _, rankings, keeps = set_metrics(units, discs, S.kappa, S.device, ep, S.gripper, False)
        everything = [np.ones(len(u.poses), bool) for u in units]
        rows = {}
        for name in (WORKSPACE, OTHER):
            rows[name] = {
                kind: np.array(
                    [
                        top_k(u.success, s, k)
                        for u, s, k in zip(units, rankings[name], masks, strict=True)
                    ]
                )
                for kind, masks in (("raw", everything), ("filtered", keeps))
            }
        report = {
            "workspace": str(disc_on_generator),
            "other": str(other),
            "units": len(units),
            "auc": {n: round(m[f"auc/{n}"], 4) for n in (WORKSPACE, OTHER)},
            "precision_top10": {
                f"{kind}/{n}": round(float(np.nanmean(rows[n][kind])), 4)
                for kind in ("raw", "filtered")
                for n in (WORKSPACE, OTHER)
            },
            "other-workspace": {
                kind: paired(rows[OTHER][kind], rows[WORKSPACE][kind], ep.bootstrap, ep.seed)
                for kind in ("raw", "filtered")
            },
        }
        write_json(out, report)
    typer.echo(report)


if __name__ == "__main__":
    app()
