"""What several experiments share: the evaluation's set-up on the default DAG's folders."""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated

import numpy as np
import typer

from opengraspgen.config import load_sections
from opengraspgen.distributed import resolve_device
from opengraspgen.evaluation.evaluate import EvaluateParams, fit_sample
from opengraspgen.evaluation.intervals import paired_ratio_difference
from opengraspgen.grippers import GripperDescription, GripperParams
from opengraspgen.labels.sampler import SamplerParams
from opengraspgen.learning.dataset import load_objects
from opengraspgen.learning.resimulate import Simulation
from opengraspgen.learning.sample_on_generator import SampleParams, run_sampling
from opengraspgen.model.discriminator import load_discriminator
from opengraspgen.pointcloud import CloudParams
from opengraspgen.sim import SimParams

# the option naming the evaluate stage's folder, for the benches that read its shards
EvaluationDir = Annotated[
    Path, typer.Option(help="The evaluate stage's folder (its generated and simulated shards).")
]
EVALUATION = Path("data/evaluate")

# the params sections the evaluation's set-up reads
SECTIONS = {
    "evaluate": EvaluateParams,
    "clouds": CloudParams,
    "gripper": GripperParams,
    "sim": SimParams,
    "sampler": SamplerParams,
}


@dataclass
class EvaluationSetup:
    """The evaluation's params, its test objects and training sample, and one discriminator (the
    on-generator one, standing in for both rankings where only it is compared)."""

    ep: EvaluateParams
    clouds: CloudParams
    gripper: GripperDescription
    sim: SimParams
    simulation: Simulation
    device: object
    discs: dict
    kappa: float
    groups: dict[str, dict]  # "test" and "fit": {object id: object}


def evaluation_setup(
    params: Path, objects: Path, parts: Path, offline: Path, generator: Path, disc: Path
) -> EvaluationSetup:
    P = load_sections(params, **SECTIONS)
    ep, gripper = P.evaluate, P.gripper.load()
    device = resolve_device(ep.device)
    model = load_discriminator(disc, device)
    test = {o.id: o for o in load_objects(objects, {"offline": offline}, ("test",))}
    fit = {o.id: o for o in fit_sample(objects, offline, generator, ep.fit_objects, ep.seed)}
    spacing = P.sampler.surface_spacing
    return EvaluationSetup(
        ep=ep,
        clouds=P.clouds,
        gripper=gripper,
        sim=P.sim,
        simulation=Simulation(objects, parts, offline, gripper, P.sim, spacing, ep.workers),
        device=device,
        discs={"on_generator": model, "offline": model},
        kappa=model[1].kappa,
        groups={"test": test, "fit": fit},
    )


TOP = 10  # the grasps handed over: the top-10 precision's 10


def top_k(success: np.ndarray, scores: np.ndarray, keep: np.ndarray) -> float:
    """Success of the TOP best-scored grasps among those kept (NaN when none is kept)."""
    idx = np.flatnonzero(keep)
    if not len(idx):
        return math.nan
    best = idx[np.argsort(-scores[idx], kind="stable")[:TOP]]
    return float(success[best].mean())


def paired(a: np.ndarray, b: np.ndarray, bootstrap: int, seed: int) -> dict:
    """a - b of the mean over units where both are defined, 95 % bootstrap interval."""
    ok = np.isfinite(a) & np.isfinite(b)
    ones = np.ones(int(ok.sum()))
    d = paired_ratio_difference((a[ok], ones), (b[ok], ones), bootstrap, seed)
    return {"units": int(ok.sum()), **{k: round(v, 4) for k, v in d.items()}}


def sample_and_simulate(
    S: EvaluationSetup,
    objs: dict,
    objects: Path,
    generator: Path,
    work: Path,
    p: SampleParams,
    label: str,
) -> Path:
    """The clouds of `objs` sampled from the generator checkpoint `generator` as the evaluation
    samples them (`p`) into work/generated, simulated with its simulator into work/simulated
    (returned); both folders are owned by the caller's bench."""
    run_sampling(
        records=[o.record for o in objs.values()],
        objects_dir=objects,
        generator_dir=generator,
        out_dir=work / "generated",
        clouds=S.clouds,
        gripper=S.gripper,
        sim=S.sim,
        p=p,
    )
    S.simulation.run(work / "generated", work / "simulated", label)
    return work / "simulated"
