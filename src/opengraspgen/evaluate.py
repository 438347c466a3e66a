"""The evaluation (docs/design.md §14): generate, score, SIMULATE on held-out test objects, and compare
three rankings of the same generated grasps.

1. The generator samples `grasps_per_cloud` grasps per test object from a complete and from a
   partial cloud (`sample_on_generator.run_sampling`, same code as the training-side stage).
2. Every grasp is shake-tested by the labelling simulator (`resimulate.run_resimulate`; the
   simulator hash is checked against the offline labels').
3. Rankings: `on_generator` (discriminator trained with on-generator data), `offline`
   (discriminator trained on offline data only), `no_discriminator` (the generator's own
   denoising score, a likelihood proxy), `random` (a seeded random order) and `oracle` (the
   simulated outcome itself: successes first, the upper bound any ranking of these grasps has).
4. Metrics (`opengraspgen.metrics`, definitions there): precision-coverage curve and AUC, top-k
   precision, coverage, EMD and nearest errors against the dense offline positives of the object.
   An evaluation unit is one (object, cloud kind); the headline keys pool both kinds, and
   `complete/...`, `partial/...`, `ycb/...` repeat them on subsets. Spread: a percentile bootstrap
   over units for each AUC and for the AUC differences (with the share of resamples in which the
   first ranking wins).
5. The same metrics after the deploy-time cloud filter (`opengraspgen.cloud_filter`: grasps the
   observed cloud shows colliding or empty are dropped before ranking), as `filtered/...` and
   `filtered/ycb/...`, with `filtered/kept_fraction` (share of generated grasps kept) and
   `filtered/units_without_grasps`. The unfiltered keys are the paper's comparison; the filtered
   ones are what a robot running `make infer` with the filter would see.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from opengraspgen import metrics
from opengraspgen.cloud_filter import CloudFilterParams, filter_grasps
from opengraspgen.distributed import Device, resolve_device
from opengraspgen.graspdata import load_objects
from opengraspgen.grippers import GripperDescription
from opengraspgen.io import derive_seed
from opengraspgen.model.checkpoint import load_discriminator
from opengraspgen.model.state import apply_transform, poses_to_state
from opengraspgen.objects.manifest import read_manifest
from opengraspgen.pointcloud import CloudParams
from opengraspgen.resimulate import run_resimulate
from opengraspgen.sample_on_generator import (
    CloudKind,
    SampleParams,
    cloud_layout,
    object_cloud,
    run_sampling,
)
from opengraspgen.shards import list_shards, object_id_of, poses_of, read_shard, read_shard_meta
from opengraspgen.sim import SimParams

RANKINGS = ("on_generator", "offline", "no_discriminator", "random", "oracle")


@dataclass(frozen=True)
class EvaluateParams:
    """`evaluate:` section of params.yaml."""

    seed: int
    grasps_per_cloud: (
        int  # generated grasps per test object and cloud kind (official inference: 200)
    )
    cloud_kinds: tuple[CloudKind, ...]
    score_draws: int  # noise draws per timestep of the generator's denoising score
    trans_radius: float  # m, coverage radius (docs/design.md §14: 1 cm)
    rot_radius: float  # rad, extra angle bound of the rotation-aware coverage
    bootstrap: int  # resamples over evaluation units for the intervals
    workers: int  # simulation processes; 0 = all cores
    threads: int  # torch CPU threads; 0 = all cores
    device: Device  # cpu | cuda | auto (a GPU when there is one)
    cloud_filter: CloudFilterParams  # the deploy-time filter behind the filtered/... keys

    def validate(self) -> None:
        if self.workers < 0:
            raise ValueError(f"workers must be >= 0 (0 = all cores), got {self.workers}")


def _units(
    test_ids: list[str], sim_dir: Path
) -> list[tuple[str, str, slice, np.ndarray, np.ndarray]]:
    """(object id, cloud kind, rows, poses, success) per evaluation unit, from the simulated shards."""
    units = []
    for p in list_shards(sim_dir):
        oid = p.name[: -len(".parquet")]
        if oid not in test_ids:
            continue
        table, meta = read_shard(p)
        poses, success = (
            poses_of(table),
            table.column("label").to_numpy(zero_copy_only=False).astype(bool),
        )
        for kind, rows in cloud_layout(meta):
            units.append((oid, kind, rows, poses[rows], success[rows]))
    return units


@torch.no_grad()
def discriminator_scores(model, kappa: float, ex, poses: np.ndarray, device) -> np.ndarray:
    """Success probabilities of poses (mesh frame) on a prepared cloud `ex` (views.Example)."""
    x = torch.from_numpy(poses_to_state(ex.to_cloud[None] @ poses, kappa)).to(device)
    return model.score(torch.from_numpy(ex.points)[None].to(device), x).cpu().numpy()


def cloud_points(ex, kappa: float) -> np.ndarray:
    """The network input `ex` (views.Example) back in the mesh frame, in metres (N, 3)."""
    return apply_transform(np.linalg.inv(ex.to_cloud), points=ex.points.astype(np.float64) / kappa)[
        0
    ]


def _subset(objects: list, rankings: dict, keeps: list[np.ndarray]) -> tuple[list, dict]:
    """The evaluation units restricted to the grasps each keep mask (G,) keeps."""
    objs = [
        metrics.ObjectEval(o.object_id, o.poses[k], o.success[k], o.gt_positives)
        for o, k in zip(objects, keeps)
    ]
    return objs, {n: [s[k] for s, k in zip(v, keeps)] for n, v in rankings.items()}


def run_evaluate(
    *,
    objects_dir: Path,
    parts_dir: Path,
    offline_dir: Path,
    generator_dir: Path,
    disc_dirs: dict[str, Path],
    work_dir: Path,
    clouds: CloudParams,
    gripper: GripperDescription,
    sim: SimParams,
    spacing: float,
    p: EvaluateParams,
    progress: bool = True,
) -> tuple[dict, list[dict], dict]:
    """Returns (metrics, curve points for the plot, report). work_dir holds the generated and the
    simulated shards (owned by this call)."""
    records = [r for r in read_manifest(objects_dir) if r.ok and r.split == "test"]
    test = {o.id: o for o in load_objects(objects_dir, {"offline": offline_dir}, ("test",))}
    records = [r for r in records if r.id in test]
    if not records:
        raise ValueError(f"{offline_dir}: no labelled test-split object to evaluate on")
    gen_dir, sim_dir = work_dir / "generated", work_dir / "simulated"
    sp = SampleParams(p.seed, p.grasps_per_cloud, p.cloud_kinds, p.score_draws, p.threads, p.device)
    run_sampling(
        records=records,
        objects_dir=objects_dir,
        generator_dir=generator_dir,
        out_dir=gen_dir,
        clouds=clouds,
        gripper=gripper,
        sim=sim,
        p=sp,
        progress=progress,
    )
    sim_report, _ = run_resimulate(
        in_dir=gen_dir,
        out_dir=sim_dir,
        objects_dir=objects_dir,
        parts_dir=parts_dir,
        offline_dir=offline_dir,
        gripper=gripper,
        sim=sim,
        spacing=spacing,
        workers=p.workers,
        progress=progress,
        desc="simulate test grasps",
    )
    device = resolve_device(p.device)
    discs = {name: load_discriminator(d, device) for name, d in disc_dirs.items()}
    kappas = {info.kappa for _, info in discs.values()}
    if len(kappas) != 1:
        raise ValueError(f"the discriminators were trained with different kappa: {sorted(kappas)}")
    kappa = kappas.pop()
    gen_scores = {}
    for path in list_shards(gen_dir):
        gen_scores[object_id_of(path)] = (
            read_shard(path)[0].column("score").to_numpy(zero_copy_only=False)
        )
    objects, rankings, kinds, sources, keeps = [], {r: [] for r in RANKINGS}, [], [], []
    for oid, kind, rows, poses, success in _units(list(test), sim_dir):
        o = test[oid]
        seed = derive_seed(p.seed, oid)
        objects.append(metrics.ObjectEval(f"{oid}:{kind}", poses, success, o.positives()))
        # the cloud the generator sampled from (same seed); both discriminators share one kappa
        ex = object_cloud(o.mesh, kind, clouds, kappa, derive_seed(seed, "cloud", kind))
        for name in ("on_generator", "offline"):
            s = discriminator_scores(discs[name][0], kappa, ex, poses, device)
            rankings[name].append(s.astype(np.float64))
        rankings["no_discriminator"].append(gen_scores[oid][rows].astype(np.float64))
        rankings["random"].append(
            np.random.default_rng(derive_seed(p.seed, "random", oid, kind)).random(len(poses))
        )
        rankings["oracle"].append(success.astype(np.float64))
        keeps.append(filter_grasps(cloud_points(ex, kappa), poses, gripper, p.cloud_filter).keep)
        kinds.append(kind)
        sources.append(o.record.source)
    out: dict[str, float] = {}
    every, is_ycb = np.ones(len(objects), bool), np.array(sources) == "ycb"
    f_objects, f_rankings = _subset(objects, rankings, keeps)
    subsets = {
        "": (every, objects, rankings),
        **{f"{k}/": (np.array(kinds) == k, objects, rankings) for k in p.cloud_kinds},
        "ycb/": (is_ycb, objects, rankings),
        "filtered/": (every, f_objects, f_rankings),
        "filtered/ycb/": (is_ycb, f_objects, f_rankings),
    }
    for prefix, (mask, objs_all, rk_all) in subsets.items():
        if not mask.any():
            continue
        objs = [o for o, m in zip(objs_all, mask) if m]
        rk = {n: [s for s, m in zip(v, mask) if m] for n, v in rk_all.items()}
        summary = metrics.summarize(
            objs,
            rk,
            trans_radius=p.trans_radius,
            rot_radius=p.rot_radius,
            symmetric=gripper.symmetry,
            rng=p.seed,
        )
        out.update({prefix + k: v for k, v in summary.items()})
    for prefix, mask in (("filtered/", every), ("filtered/ycb/", is_ycb)):
        if mask.any():
            kept = [k for k, m in zip(keeps, mask) if m]
            out[prefix + "kept_fraction"] = float(np.concatenate(kept).mean())
            out[prefix + "units_without_grasps"] = float(sum(not k.any() for k in kept))
    for name in RANKINGS:
        iv = metrics.bootstrap_auc_interval(
            objects, rankings[name], p.bootstrap, p.seed, p.trans_radius
        )
        out[f"auc_ci95_low/{name}"], out[f"auc_ci95_high/{name}"] = iv["low"], iv["high"]
    for a, b in (
        ("on_generator", "offline"),
        ("offline", "no_discriminator"),
        ("on_generator", "no_discriminator"),
    ):
        d = metrics.bootstrap_auc_difference(
            objects, rankings[a], rankings[b], p.bootstrap, p.seed, trans_radius=p.trans_radius
        )
        for k in ("estimate", "low", "high", "p_a_gt_b"):
            out[f"auc_diff/{a}-{b}/{k}"] = d[k]
    curves = metrics.ranking_curves(objects, rankings, trans_radius=p.trans_radius)
    clean = {k: (round(v, 6) if math.isfinite(v) else None) for k, v in out.items()}
    report = {
        "n_units": len(objects),
        "test_objects": sorted(test),
        "simulation": sim_report,
        "generator_shards": str(gen_dir),
        "generator": read_shard_meta(list_shards(gen_dir)[0]).get("generator"),
    }
    return clean, metrics.curve_points(curves), report
