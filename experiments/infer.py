"""`make bench-infer`: inference latency and discriminator memory -> reports/bench/infer.json.

- infer_ms_median (and p90): one object, a 2048-point cloud, 200 grasps, the default reverse steps (25 of the trained 50), plus
  discriminator scoring - `GraspPredictor.predict` end to end without outlier removal - wall
  milliseconds over `--repeats` runs after warm-up, in this process with torch's default threads.
- infer_refined_ms_median (and p90): the same with every grasp refined against the cloud before
  scoring (`opengraspgen.deploy.refine`, `make infer --refine`).
- infer_aligned_ms_median, infer_aligned_refined_ms_median (and p90): with every grasp first
  turned onto the cloud's normals (`opengraspgen.deploy.align`, `make infer --align`), then refined.
- phases_ms: the median per phase of the plain inference (`predict(timings=...)`): prepare
  (down-sampling, resampling, centring), encoder, reverse_loop (reverse_step: the median of one
  step), align_refine, scoring, filters; their sum is the run's wall time up to a few
  timer calls.
- infer_training_form_ms_median: the same plain inference with the networks in their training
  form (`TrainingForm`), run by run interleaved with the default, and `infer_interleaved_ms_median`
  (the default of those same runs): this VM's speed drifts by a third within minutes, so only
  interleaved runs compare two forms.
- reverse_loop_ms: the reverse steps alone, in the form inference runs them
  (`deploy.reverse.ReverseLoop`: the per-cloud and per-step terms once) and in the training form
  (`GraspGenerator.sample`), interleaved in the same sitting, with the share saved; and the
  arithmetic: multiply-adds per grasp and step of each form and the GFLOP/s the machine reached.
- disc_peak_mb_2000: peak resident-memory growth (MiB) while scoring 2000 grasps on one cloud, in
  a fresh subprocess (ru_maxrss after warm-up vs after scoring). `disc_memory` lists the same for
  other grasp and point counts, which shows the growth is in grasps only (no grasps x points term).
- Uses the trained checkpoints when they exist (`weights: trained`), else freshly initialised
  networks of the params' architecture (latency and memory do not depend on the weights).
- With a GPU (`--device cuda`), the same on the GPU, with the card's name.
"""

from __future__ import annotations

import json
import platform
import resource
import statistics
import subprocess
import sys
import time
from pathlib import Path
from typing import Annotated

import numpy as np
import torch
import trimesh
import typer

from opengraspgen.cli import dag_paths
from opengraspgen.config import load_sections, to_dict
from opengraspgen.deploy import options as opt
from opengraspgen.deploy.align import DEFAULT as ALIGN_DEFAULT
from opengraspgen.deploy.predictor import SAMPLE_STEPS, GraspPredictor
from opengraspgen.deploy.refine import DEFAULT as REFINE_DEFAULT
from opengraspgen.grippers import GripperParams
from opengraspgen.io import write_json
from opengraspgen.learning.train_discriminator import TrainDiscriminatorParams
from opengraspgen.learning.train_generator import TrainGeneratorParams
from opengraspgen.model.checkpoint import CheckpointInfo
from opengraspgen.model.discriminator import DiscriminatorConfig, GraspDiscriminator
from opengraspgen.model.generator import GraspGenerator
from opengraspgen.pointcloud import complete_cloud

app = typer.Typer(add_completion=False, help=__doc__)


def predictor(
    params: Path, gen_dir: Path, disc_dir: Path, device: str
) -> tuple[GraspPredictor, str]:
    if (gen_dir / "weights.pt").is_file() and (disc_dir / "weights.pt").is_file():
        return GraspPredictor.load(gen_dir, disc_dir, device), "trained"
    P = load_sections(
        params,
        train_generator=TrainGeneratorParams,
        train_discriminator=TrainDiscriminatorParams,
        gripper=GripperParams,
    )
    tg, td, gripper = P.train_generator, P.train_discriminator, P.gripper.load()
    torch.manual_seed(0)
    kappa = 4.0
    g = GraspGenerator(tg.network(gripper.grasp_center, kappa))
    local = td.local_geometry.config(gripper.grasp_center, kappa)
    d = GraspDiscriminator(
        DiscriminatorConfig(tg.model.encoder, td.hidden, td.fourier_bands, td.n_res_blocks, local),
        encoder=g.encoder,
    )
    info = CheckpointInfo(kappa=kappa, num_points=2048, gripper=gripper.name)
    return GraspPredictor(g.to(device), info, d.to(device), info, device), "untrained (random init)"


def test_cloud(n: int) -> np.ndarray:
    mesh = trimesh.creation.capsule(height=0.12, radius=0.03)  # a bottle-sized object
    return complete_cloud(mesh, n, np.random.default_rng(0))


def phases(pred: GraspPredictor, points: np.ndarray, grasps: int, repeats: int) -> dict:
    """The median wall ms of each of predict's phases over `repeats` runs (after 3 warm-ups)."""
    runs = []
    for i in range(repeats + 3):
        t: dict = {}
        pred.predict(points, n_samples=grasps, remove_outliers=False, seed=i, timings=t)
        if i >= 3:
            runs.append(t)
    out = {
        k: round(statistics.median(r[k] for r in runs), 2) for k in runs[0] if k != "reverse_steps"
    }
    out["reverse_step"] = round(statistics.median(s for r in runs for s in r["reverse_steps"]), 2)
    return out


def macs_per_grasp_step(g: GraspGenerator, inference_form: bool) -> int:
    """Multiply-adds of one grasp through one reverse step: every Linear a grasp's row passes.
    The training form: the timestep MLP, the grasp MLP, the whole fusion, the blocks, the head;
    the inference form (deploy.reverse): the grasp MLP's first layer, its last one merged with
    the grasp third of the fusion, the blocks, the head; both the local geometry, if any."""
    h = g.cfg.hidden

    def macs(*mods: torch.nn.Module) -> int:
        return sum(
            m.in_features * m.out_features
            for mod in mods
            for m in mod.modules()
            if isinstance(m, torch.nn.Linear)
        )

    first, _, last = g.grasp_mlp.mlp
    after = macs(g.blocks, g.head)
    local = 0  # the local geometry: its per-point MLP on each neighbour, its output layer
    if g.local is not None:
        local = g.local.k * macs(g.local.mlp) + macs(g.local.out) + (h * h if inference_form else 0)
    if inference_form:
        return macs(first) + last.in_features * h + after + local
    return macs(g.grasp_mlp, g.fuse, g.time_mlp) + after + local


def reverse_steps(pred: GraspPredictor) -> int:
    """The reverse steps `predict` runs by default (SAMPLE_STEPS of the trained timesteps)."""
    return pred.generator.reverse_steps(SAMPLE_STEPS) or pred.generator.num_steps


def reverse_loop_ab(pred: GraspPredictor, points: np.ndarray, grasps: int, repeats: int) -> dict:
    """The reverse loop in inference's form and in the training form, interleaved run by run."""
    g = pred.generator
    n_steps = reverse_steps(pred)
    steps = g.reverse_steps(SAMPLE_STEPS)
    with torch.no_grad():
        obj = g.encode(torch.from_numpy(points * pred.kappa)[None].float())
        index = torch.zeros(grasps, dtype=torch.long)
        forms = {
            "inference_form": lambda i: pred.reverse.sample(
                obj, grasps, torch.Generator().manual_seed(i), 0.5, steps=steps
            ),
            "training_form": lambda i: g.sample(
                obj, index, torch.Generator().manual_seed(i), 0.5, steps
            ),
        }
        ms: dict[str, list[float]] = {k: [] for k in forms}
        for i in range(repeats + 3):
            for name, f in forms.items():
                t0 = time.perf_counter()
                f(i)
                if i >= 3:
                    ms[name].append((time.perf_counter() - t0) * 1000)
    med = {k: statistics.median(v) for k, v in ms.items()}
    out = {f"{k}_median": round(v, 2) for k, v in med.items()}
    out["saved_share"] = round(1 - med["inference_form"] / med["training_form"], 3)
    for name, hoisted in (("inference_form", True), ("training_form", False)):
        macs = macs_per_grasp_step(g, hoisted)
        out[f"{name}_macs_per_grasp_step"] = macs
        out[f"{name}_gflops"] = round(2 * macs * grasps * n_steps / med[name] / 1e6, 1)
    return out


class TrainingForm:
    """The predictor's `reverse` and `scorer` as the training form runs them (GraspGenerator.sample,
    GraspDiscriminator.logits): what inference ran before deploy.reverse."""

    def __init__(self, pred: GraspPredictor):
        self.g, self.d = pred.generator, pred.disc

    def sample(self, obj, n, generator, noise_scale, on_step=None, guide=None, steps=None):
        if guide is not None:
            raise ValueError("the training form has no guided sampling (plain inference only)")
        return self.g.sample(obj, torch.zeros(n, dtype=torch.long), generator, noise_scale, steps)

    def logits(self, ctx, x):
        return self.d.logits(ctx, torch.zeros(len(x), dtype=torch.long), x)


def interleaved(pred: GraspPredictor, points: np.ndarray, grasps: int, repeats: int) -> dict:
    """Plain inference in the inference form and in the training form, alternating run by run."""
    fast, slow = (pred.reverse, pred.scorer), TrainingForm(pred)
    ms: dict[str, list[float]] = {"infer_interleaved": [], "infer_training_form": []}
    try:
        for i in range(repeats + 3):
            for name, (rev, sc) in (
                ("infer_interleaved", fast),
                ("infer_training_form", (slow, slow)),
            ):
                pred.reverse, pred.scorer = rev, sc
                t0 = time.perf_counter()
                pred.predict(points, n_samples=grasps, remove_outliers=False, seed=i)
                if i >= 3:
                    ms[name].append((time.perf_counter() - t0) * 1000)
    finally:
        pred.reverse, pred.scorer = fast
    return {f"{k}_ms_median": round(statistics.median(v), 2) for k, v in ms.items()}


def latency(
    pred: GraspPredictor,
    points: np.ndarray,
    grasps: int,
    repeats: int,
    device: str,
    refine: tuple | None = None,
    align: tuple | None = None,
) -> list[float]:
    """Wall milliseconds of `repeats` predictions (after 3 warm-up runs); `refine`, `align` as
    predict's."""
    out = []
    for i in range(repeats + 3):
        if device == "cuda":
            torch.cuda.synchronize()
        t0 = time.perf_counter()
        pred.predict(
            points, n_samples=grasps, remove_outliers=False, seed=i, refine=refine, align=align
        )
        if device == "cuda":
            torch.cuda.synchronize()
        if i >= 3:
            out.append((time.perf_counter() - t0) * 1000)
    return out


@app.command("memory", hidden=True)
def memory(params: Path, gen_dir: Path, disc_dir: Path, grasps: int, points: int) -> None:
    """(subprocess) peak RSS growth of scoring `grasps` grasps on a `points`-point cloud."""
    torch.set_num_threads(1)
    pred, _ = predictor(params, gen_dir, disc_dir, "cpu")
    pred.num_points = points
    cloud = test_cloud(points)
    pred.predict(cloud, n_samples=8, remove_outliers=False)  # warm-up: libraries, kernels
    before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    with torch.no_grad():
        points_k = torch.from_numpy(cloud * pred.kappa)[None]
        ctx = pred.disc.context(points_k, pred.generator.encoder(points_k))
        x = torch.randn(grasps, 6).clamp(-1, 1)
        pred.disc.logits(ctx, torch.zeros(grasps, dtype=torch.long), x)
    after = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    print(json.dumps({"peak_mb": (after - before) / 1024}))


def measure_memory(params: Path, gen_dir: Path, disc_dir: Path, grasps: int, points: int) -> float:
    r = subprocess.run(
        [
            sys.executable,
            "-m",
            "experiments.infer",
            "memory",
            str(params),
            str(gen_dir),
            str(disc_dir),
            str(grasps),
            str(points),
        ],
        capture_output=True,
        text=True,
        check=True,
    )
    return round(json.loads(r.stdout.strip().splitlines()[-1])["peak_mb"], 2)


@app.command("run")
@dag_paths()
def main(
    params: Path,
    generator: opt.GeneratorOpt = opt.GENERATOR,
    discriminator: opt.DiscriminatorOpt = opt.DISCRIMINATOR,
    out: Annotated[Path, typer.Option(help="Benchmark JSON.")] = Path("reports/bench/infer.json"),
    repeats: Annotated[int, typer.Option(help="Timed runs (after 3 warm-up runs).")] = 30,
    device: Annotated[str, typer.Option(help="cpu | cuda")] = "cpu",
) -> None:
    """Time one inference (2048 points, 200 grasps, the default reverse steps, scoring) and measure scoring memory."""
    pred, weights = predictor(params, generator, discriminator, device)
    points = test_cloud(2048)
    pred.num_points = 2048
    gripper = GripperParams(pred.gripper).load()
    refine, align = (gripper, REFINE_DEFAULT), (gripper, ALIGN_DEFAULT)
    corrections = {  # name -> (refine, align) as predict's
        "infer": (None, None),
        "infer_refined": (refine, None),
        "infer_aligned": (None, align),
        "infer_aligned_refined": (refine, align),
    }
    result = {}
    for name, (r, a) in corrections.items():
        ms = latency(pred, points, 200, repeats, device, r, a)
        result[f"{name}_ms_median"] = round(statistics.median(ms), 2)
        result[f"{name}_ms_p90"] = round(float(np.percentile(ms, 90)), 2)
    result["phases_ms"] = phases(pred, points, 200, repeats)
    result |= interleaved(pred, points, 200, repeats)
    result["reverse_loop_ms"] = reverse_loop_ab(pred, points, 200, repeats)
    result |= {
        "points": 2048,
        "grasps": 200,
        "diffusion_steps": reverse_steps(pred),
        "trained_timesteps": pred.generator.num_steps,
        "repeats": repeats,
        "weights": weights,
        "encoder": pred.generator.cfg.encoder.kind,
        "device": device if device == "cpu" else torch.cuda.get_device_name(0),
        "torch_threads": torch.get_num_threads(),
        "cpu": platform.processor() or platform.machine(),
        "shared_encoder_pass": pred.shared_encoder,
    }
    if device == "cpu":
        mem = [
            {
                "grasps": g,
                "points": n,
                "peak_mb": measure_memory(params, generator, discriminator, g, n),
            }
            for g, n in ((500, 2048), (2000, 2048), (8000, 2048), (2000, 4096))
        ]
        result["disc_peak_mb_2000"] = next(
            m["peak_mb"] for m in mem if m["grasps"] == 2000 and m["points"] == 2048
        )
        result["disc_memory"] = mem
    result["model"] = {
        "generator": to_dict(pred.generator.cfg)["hidden"],
        "encoder": pred.generator.cfg.encoder.kind,
    }
    write_json(out, result)
    typer.echo(json.dumps({k: v for k, v in result.items() if k != "disc_memory"}, indent=1))


if __name__ == "__main__":
    app()
