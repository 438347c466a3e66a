"""Sample the trained generator on objects (docs/design.md §13): the `sample_on_generator` stage, also used
by `evaluate` for the held-out objects.

For each object and each cloud kind (complete surface samples; one partial single-view render)
the generator draws N grasps; each gets the generator's own score (`denoising_score`, a likelihood
proxy). One shard per object in the common schema, source `on_generator`, outcome -1 (not
simulated yet): grasp indices [0, N) come from the first cloud kind, [N, 2N) from the second,
which the shard metadata key `clouds` spells out.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

import numpy as np
import torch
from tqdm import tqdm

from opengraspgen.distributed import Device, resolve_device
from opengraspgen.grippers import GripperDescription
from opengraspgen.io import derive_seed, file_sha256, replace_dir
from opengraspgen.learning.sampling import generate
from opengraspgen.learning.views import complete_view, make_example, partial_view
from opengraspgen.model.checkpoint import WEIGHTS, load_generator
from opengraspgen.model.generator import GraspGenerator
from opengraspgen.model.state import poses_to_state
from opengraspgen.objects.manifest import ObjectRecord, load_object_mesh
from opengraspgen.pointcloud import CloudParams, NotVisibleError
from opengraspgen.provenance import MODEL_LIBRARIES
from opengraspgen.shards import (
    MOTION_COLUMNS,
    NOT_SIMULATED,
    SHARD_FILES,
    ShardMeta,
    libraries_json,
    make_table,
    shard_name,
    write_shard,
)
from opengraspgen.sim import SimParams, sim_params_hash

CloudKind = Literal["complete", "partial"]


@dataclass(frozen=True)
class SampleParams:
    """`sample_on_generator:` section of params.yaml."""

    seed: int  # cloud renders and diffusion noise
    grasps_per_cloud: int  # N grasps per object and cloud kind (official: 2000 per object)
    cloud_kinds: tuple[CloudKind, ...]  # which clouds to sample from, in grasp-index order
    score_draws: int  # noise draws per timestep for the generator's denoising score
    threads: int  # torch CPU threads; 0 = all cores
    device: Device  # cpu | cuda | auto (a GPU when there is one)
    noise_scale: float = 1.0  # reverse steps' noise x this (1 = DDPM; GraspGenerator.sample)
    sample_steps: int = (
        0  # at most this many reverse steps, the trained T's evenly spaced (0 = all)
    )

    def validate(self) -> None:
        if self.grasps_per_cloud < 1 or not self.cloud_kinds:
            raise ValueError("grasps_per_cloud must be >= 1 and cloud_kinds non-empty")
        if not 0.0 <= self.noise_scale <= 1.0:
            raise ValueError(f"noise_scale must be in [0, 1], got {self.noise_scale}")
        if self.sample_steps < 0:
            raise ValueError(f"sample_steps must be >= 0 (0 = all T), got {self.sample_steps}")


def object_cloud(mesh, kind: CloudKind, clouds: CloudParams, kappa: float, seed: int):
    """The (unaugmented) network input for one object and cloud kind, seeded."""
    rng = np.random.default_rng(seed)
    view = (
        complete_view(mesh, clouds, rng) if kind == "complete" else partial_view(mesh, clouds, rng)
    )
    return make_example(view, clouds, kappa, rng, augment=False)


def cloud_layout(meta: dict) -> list[tuple[str, slice]]:
    """(cloud kind, rows) per cloud of a generated shard, from its "clouds" metadata, which
    `run_sampling` writes as "complete:0-99;partial:100-199" (inclusive row ranges)."""
    out = []
    for part in filter(None, (meta.get("clouds") or "").split(";")):
        kind, rows = part.split(":")
        first, last = (int(x) for x in rows.split("-"))
        out.append((kind, slice(first, last + 1)))
    return out


@torch.no_grad()
def sample_object(
    model: GraspGenerator,
    mesh,
    clouds: CloudParams,
    kappa: float,
    n: int,
    kinds: tuple[CloudKind, ...],
    seed: int,
    score_draws: int,
    device: torch.device | str = "cpu",
    noise_scale: float = 1.0,
    cloud: Callable = object_cloud,
    steps: int | None = None,
) -> tuple[np.ndarray, np.ndarray, list[str]]:
    """(poses (K*n, 4, 4) mesh frame, generator scores (K*n,), layout strings) for one object.
    `cloud(mesh, kind, clouds, kappa, seed)` makes each input (the evaluation's table units
    pass theirs)."""
    poses, scores, layout = [], [], []
    for k, kind in enumerate(kinds):
        try:
            ex = cloud(mesh, kind, clouds, kappa, derive_seed(seed, "cloud", kind))
        except NotVisibleError:
            continue  # a partial render that sees nothing: that kind is left out for this object
        p = generate(
            model,
            ex.points,
            n,
            kappa,
            ex.to_cloud,
            derive_seed(seed, "sample", kind),
            device,
            noise_scale,
            steps,
        )
        x0 = torch.from_numpy(poses_to_state(ex.to_cloud[None] @ p, kappa, model.cfg.rotation)).to(
            device
        )
        obj = model.encode(torch.from_numpy(ex.points)[None].to(device))
        g = torch.Generator(device=device).manual_seed(derive_seed(seed, "score", kind))
        s = model.denoising_score(
            obj, torch.zeros(n, dtype=torch.long, device=device), x0, score_draws, g, steps
        )
        start = sum(len(q) for q in poses)
        layout.append(f"{kind}:{start}-{start + n - 1}")
        poses.append(p)
        scores.append(s.cpu().numpy())
    if not poses:
        return np.zeros((0, 4, 4)), np.zeros(0, np.float32), []
    return np.concatenate(poses), np.concatenate(scores).astype(np.float32), layout


def unsimulated_table(object_id: str, poses: np.ndarray, scores: np.ndarray):
    n = len(poses)
    nan = np.full(n, np.nan)
    return make_table(
        object_id,
        poses,
        np.full(n, NOT_SIMULATED, np.int8),
        {c: nan for c in MOTION_COLUMNS},
        nan,
        nan,
        source="on_generator",
        score=scores,
    )


def run_sampling(
    *,
    records: list[ObjectRecord],
    objects_dir: Path,
    generator_dir: Path,
    out_dir: Path,
    clouds: CloudParams,
    gripper: GripperDescription,
    sim: SimParams,
    p: SampleParams,
    progress: bool = True,
    cloud: Callable = object_cloud,
) -> dict:
    """Write one unsimulated shard per object into out_dir (which this call owns); returns a
    report. `cloud` makes each input, as in `sample_object`."""
    if p.threads:
        torch.set_num_threads(p.threads)
    device = resolve_device(p.device)
    model, cfg = load_generator(generator_dir, device)
    kappa = cfg.kappa
    if cfg.gripper != gripper.name:
        raise ValueError(
            f"{generator_dir}: generator trained for gripper {cfg.gripper!r}, params say {gripper.name!r}"
        )
    meta_common = (("generator", file_sha256(Path(generator_dir) / WEIGHTS)), ("seed", str(p.seed)))
    # The old shards stay whole until the new set is complete (a late failure loses nothing).
    with replace_dir(out_dir, "sample_on_generator", SHARD_FILES) as staging:
        report = {"n_objects": 0, "n_grasps": 0, "objects_without_partial_view": []}
        for rec in tqdm(records, desc="sample generator", disable=not progress, unit="obj"):
            mesh = load_object_mesh(objects_dir, rec)
            poses, scores, layout = sample_object(
                model,
                mesh,
                clouds,
                kappa,
                p.grasps_per_cloud,
                p.cloud_kinds,
                derive_seed(p.seed, rec.id),
                p.score_draws,
                device,
                p.noise_scale,
                cloud,
                model.reverse_steps(p.sample_steps),
            )
            if len(layout) < len(p.cloud_kinds):
                report["objects_without_partial_view"].append(rec.id)
            meta = ShardMeta(
                gripper.name,
                sim_params_hash(gripper, sim),
                extra=(*meta_common, ("clouds", ";".join(layout))),
                libraries=libraries_json(MODEL_LIBRARIES),
            )
            write_shard(
                staging / shard_name(rec.id), unsimulated_table(rec.id, poses, scores), meta
            )
            report["n_objects"] += 1
            report["n_grasps"] += len(poses)
    return report
