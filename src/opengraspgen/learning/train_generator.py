"""Training the grasp generator (docs/design.md §12) on the offline positives of the train split.

Each step draws a global batch of `batch_objects` objects (with replacement) x
`grasps_per_object` positives (with replacement). An object's example comes from one of its
pre-rendered views (complete, or partial with probability `clouds.partial_fraction`; a partial view
only offers the positives whose TCP is near visible points), resampled, with outliers and a random
rotation (views.make_example). Every draw is seeded by (seed, step, item), so the batch - and under
DDP each rank's slice of it - does not depend on the number of processes.

Validation objects (carved from the train split, learning.dataset.split_validation) are sampled every
`val_every` steps from a fixed complete cloud: mean translation / rotation error of each generated
grasp to its nearest ground-truth positive, and coverage (share of positives with a generated
grasp within 1 cm).

With `ema_decay` > 0 the checkpoint holds the exponential moving average of the weights
(training.EMA), which is what sampling uses; validation then reports both the EMA's `val_*` and
the optimiser's own `raw_val_*`. `precision: bf16` computes the loss under bf16 autocast
(training.autocast).
"""

from __future__ import annotations

import dataclasses
import time
import warnings
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from tqdm import tqdm

from opengraspgen import distributed as ddp
from opengraspgen import metrics
from opengraspgen.config import to_dict
from opengraspgen.grippers import GripperDescription
from opengraspgen.io import derive_seed, finite_or_none
from opengraspgen.learning.dataset import ObjectGrasps, load_objects, split_validation
from opengraspgen.learning.sampling import generate
from opengraspgen.learning.training import (
    EMA,
    LossCurve,
    Precision,
    autocast,
    cosine_lr,
    due,
    finish,
    native_bf16,
    optimizer_step,
)
from opengraspgen.learning.views import (
    View,
    build_views,
    make_example,
    validation_example,
    visible,
)
from opengraspgen.model.checkpoint import CheckpointInfo
from opengraspgen.model.generator import GeneratorConfig, GraspGenerator
from opengraspgen.model.local_geometry import LocalGeometryParams
from opengraspgen.model.state import Rotation, state_dim
from opengraspgen.pointcloud import CloudParams


@dataclass(frozen=True)
class TrainGeneratorParams:
    """`train_generator:` section of params.yaml."""

    seed: int  # model init and every batch draw
    steps: int  # optimiser steps
    batch_objects: int  # objects per GLOBAL batch (split across DDP processes)
    grasps_per_object: int  # positives drawn per object per step (with replacement)
    lr: float  # AdamW peak learning rate, per global batch
    weight_decay: float
    warmup_steps: int  # linear warm-up, then cosine decay to lr_final_fraction * lr
    lr_final_fraction: float
    grad_clip: float  # max global gradient norm (0 = off)
    val_fraction: float  # share of train-split objects held out for validation
    val_every: int  # steps between validations (and at the end)
    val_grasps: int  # grasps sampled per validation object
    log_every: int  # steps between loss-curve points
    partial_views: int  # partial renders per object, drawn from during training
    threads: int  # torch CPU threads; 0 = all cores
    device: ddp.Device  # cpu | cuda | auto (a GPU when there is one)
    ema_decay: float  # the sampled weights are an EMA of the trained ones (0 = off: the last ones)
    precision: Precision  # float32 | bf16 (autocast of the loss; weights and AdamW stay float32)
    model: GeneratorConfig
    local_geometry: LocalGeometryParams  # each grasp reads the cloud around its TCP (0 points: off)

    def network(self, tcp: tuple[float, float, float], kappa: float) -> GeneratorConfig:
        """The network's config: `model` with the local geometry centred on the gripper's TCP
        (`tcp`, base frame, m) at this kappa."""
        return dataclasses.replace(self.model, local=self.local_geometry.config(tcp, kappa))

    def validate(self) -> None:
        if self.steps < 1 or self.batch_objects < 1 or self.grasps_per_object < 1:
            raise ValueError("steps, batch_objects and grasps_per_object must be >= 1")
        if not 0 <= self.val_fraction < 1:
            raise ValueError(f"val_fraction must be in [0, 1), got {self.val_fraction}")
        if not 0 <= self.ema_decay < 1:
            raise ValueError(f"ema_decay must be in [0, 1), got {self.ema_decay}")
        if self.model.local is not None:
            raise ValueError("model.local is not a key: set local_geometry instead")


@dataclass
class TrainObject:
    obj: ObjectGrasps
    positives: np.ndarray  # (P, 4, 4) mesh frame
    views: list[View]
    visible: list[np.ndarray]  # per view, (P,) bool


def lr_at(step: int, p: TrainGeneratorParams) -> float:
    return cosine_lr(step, p.lr, p.steps, p.warmup_steps, p.lr_final_fraction)


def prepare_objects(
    objs: list[ObjectGrasps],
    clouds: CloudParams,
    gripper: GripperDescription,
    n_partial: int,
    seed: int,
    progress: bool = False,
) -> list[TrainObject]:
    out = []
    for o in tqdm(objs, desc="render views", disable=not progress, unit="obj"):
        pos = o.positives()
        if len(pos) == 0:
            continue
        views = build_views(o.mesh, clouds, n_partial, derive_seed(seed, "views", o.id))
        vis = [visible(v, pos, gripper.depth, clouds.visible_radius) for v in views]
        out.append(TrainObject(o, pos, views, vis))
    if not out:
        raise ValueError(
            "no training object has a positive grasp: nothing to train the generator on"
        )
    return out


def draw_item(
    objs: list[TrainObject],
    clouds: CloudParams,
    kappa: float,
    grasps: int,
    num_steps: int,
    rng: np.random.Generator,
    rotation: Rotation = "axis_angle",
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """One batch item: (points (N,3), states (G,D), timesteps (G,), noise (G,D)), D = 6 or 9."""
    o = objs[int(rng.integers(len(objs)))]
    v = 0
    partial = [i for i in range(1, len(o.views)) if o.visible[i].any()]
    if partial and rng.random() < clouds.partial_fraction:
        v = partial[int(rng.integers(len(partial)))]
    allowed = np.flatnonzero(o.visible[v])
    pick = o.positives[allowed[rng.integers(len(allowed), size=grasps)]]
    ex = make_example(o.views[v], clouds, kappa, rng, pick, augment=True, rotation=rotation)
    t = rng.integers(0, num_steps, size=grasps)
    noise = rng.standard_normal((grasps, state_dim(rotation))).astype(np.float32)
    return ex.points, ex.states, t, noise


def collate(items: list[tuple]) -> tuple[torch.Tensor, ...]:
    pts = torch.from_numpy(np.stack([i[0] for i in items]))
    index = torch.cat([torch.full((len(i[1]),), k, dtype=torch.long) for k, i in enumerate(items)])
    x0 = torch.from_numpy(np.concatenate([i[1] for i in items]))
    t = torch.from_numpy(np.concatenate([i[2] for i in items])).long()
    noise = torch.from_numpy(np.concatenate([i[3] for i in items]))
    return pts, index, x0, t, noise


def draw_batch(
    objs: list[TrainObject],
    clouds: CloudParams,
    kappa: float,
    p: TrainGeneratorParams,
    num_steps: int,
    step: int,
    items,
) -> tuple[torch.Tensor, ...]:
    """Step `step`'s batch items `items` (indices into the global batch), collated: (points,
    index, x0, t, noise). Item i is drawn from its own seed (p.seed, step, i), so the global batch
    is the same however it is split across processes."""
    return collate(
        [
            draw_item(
                objs,
                clouds,
                kappa,
                p.grasps_per_object,
                num_steps,
                np.random.default_rng(derive_seed(p.seed, "step", step, "item", i)),
                p.model.rotation,
            )
            for i in items
        ]
    )


def validation_poses(
    model: GraspGenerator,
    val: list[ObjectGrasps],
    clouds: CloudParams,
    kappa: float,
    n: int,
    seed: int,
    device: torch.device | str = "cpu",
) -> Iterator[tuple[ObjectGrasps, np.ndarray, np.ndarray]]:
    """(object, positives (P,4,4), n generated poses (n,4,4)) per validation object with a
    positive, each generated from the object's fixed complete cloud (`validation_example`)."""
    for o in val:
        gt = o.positives()
        if len(gt) == 0:
            continue
        ex = validation_example(o.mesh, o.id, clouds, kappa, seed)
        poses = generate(
            model, ex.points, n, kappa, ex.to_cloud, derive_seed(seed, "val-sample", o.id), device
        )
        yield o, gt, poses


def validate(
    model: GraspGenerator,
    val: list[ObjectGrasps],
    clouds: CloudParams,
    kappa: float,
    n: int,
    seed: int,
    device: torch.device,
    symmetry: metrics.Symmetry = True,
) -> dict:
    trans, rot, cov = [], [], []
    for _, gt, poses in validation_poses(model, val, clouds, kappa, n, seed, device):
        te, re = metrics.nearest_errors(poses, gt, symmetry)
        trans.append(float(np.mean(te)))
        rot.append(float(np.mean(re)))
        cov.append(float(metrics.coverage_matrix(poses, gt).any(0).mean()))
    if not trans:
        return {}
    return finite_or_none(
        {
            "val_trans_err_m": float(np.mean(trans)),
            "val_rot_err_rad": float(np.mean(rot)),
            "val_coverage": float(np.mean(cov)),
        }
    )


def validation_row(
    step: int,
    sampled: GraspGenerator,
    trained: GraspGenerator | None,
    val: list[ObjectGrasps],
    clouds: CloudParams,
    kappa: float,
    p: TrainGeneratorParams,
    device: torch.device,
    symmetry: metrics.Symmetry,
) -> dict:
    """{step, val_* of the sampled (checkpoint) weights, and raw_val_* of the optimiser's own
    weights when they differ (`trained`, under EMA)}. Leaves both models in eval mode."""
    sampled.eval()
    row = {
        "step": step,
        **validate(sampled, val, clouds, kappa, p.val_grasps, p.seed, device, symmetry),
    }
    if trained is not None:
        trained.eval()
        raw = validate(trained, val, clouds, kappa, p.val_grasps, p.seed, device, symmetry)
        row.update({f"raw_{k}": v for k, v in raw.items()})
    return row


def train_generator(
    *,
    objects_dir: Path,
    shards_dir: Path,
    kappa: float,
    gripper: GripperDescription,
    clouds: CloudParams,
    p: TrainGeneratorParams,
    out_dir: Path,
    plots_dir: Path,
    progress: bool = True,
) -> tuple[dict, dict]:
    """Train, write the checkpoint (out_dir) and the curves (plots_dir); returns (metrics, timings).
    Under torchrun only rank 0 writes."""
    t0 = time.perf_counter()
    d = ddp.setup(p.device)
    if p.precision == "bf16" and not native_bf16(d.device):
        warnings.warn(
            f"train_generator.precision: bf16 on {d.device}, which has no native bf16: "
            "emulated bf16 was measured 10x slower than float32 (docs/learning.md)",
            stacklevel=2,
        )
    if p.threads:
        torch.set_num_threads(p.threads)
    objs = load_objects(objects_dir, {"offline": shards_dir}, ("train",))
    train, val = split_validation(objs, p.val_fraction)
    tobjs = prepare_objects(train, clouds, gripper, p.partial_views, p.seed, progress and d.main)
    torch.manual_seed(p.seed)
    net_cfg = p.network(gripper.grasp_center, kappa)
    model = GraspGenerator(net_cfg).to(d.device)
    ema = EMA(model, p.ema_decay) if p.ema_decay else None  # a copy of the bare model
    net = ddp.wrap(model, d)
    sampled = ema.model if ema else model  # the weights the checkpoint keeps
    opt = torch.optim.AdamW(model.parameters(), lr=p.lr, weight_decay=p.weight_decay)
    curve, val_rows = LossCurve(p.log_every, p.steps), []
    t_prep = time.perf_counter() - t0
    bar = tqdm(
        range(p.steps), desc="train generator", disable=not (progress and d.main), unit="step"
    )
    for step in bar:
        lr = lr_at(step, p)
        for gparam in opt.param_groups:
            gparam["lr"] = lr
        batch = draw_batch(tobjs, clouds, kappa, p, model.num_steps, step, d.items(p.batch_objects))
        model.train()
        with autocast(d.device, p.precision):
            loss = net(*(a.to(d.device) for a in batch)).float()  # forward() is the loss
        optimizer_step(opt, loss, model.parameters(), p.grad_clip)  # DDP all-reduces the grads
        if ema:
            ema.update(model, step)
        row = curve.add(step, ddp.mean_across(float(loss.item()), d), lr)
        if row:
            bar.set_postfix(loss=f"{row['loss']:.4f}")
        if d.main and val and due(step, p.val_every, p.steps):
            val_rows.append(
                validation_row(
                    step + 1,
                    sampled,
                    model if ema else None,
                    val,
                    clouds,
                    kappa,
                    p,
                    d.device,
                    gripper.symmetry,
                )
            )
    t_train = time.perf_counter() - t0 - t_prep
    result = {
        "final_loss": curve.rows[-1]["loss"],
        "n_train_objects": len(tobjs),
        "n_val_objects": len(val),
        **{k: v for k, v in (val_rows[-1] if val_rows else {}).items() if k != "step"},
    }
    info = CheckpointInfo(
        kappa,
        clouds.num_points,
        gripper.name,
        to_dict(clouds),
        # the network's config goes in as the checkpoint's model (local geometry included)
        {k: v for k, v in to_dict(p).items() if k not in ("model", "local_geometry")},
        val_objects=tuple(o.id for o in val),
    )
    if not finish(d, out_dir, "generator", sampled, net_cfg, info, plots_dir, curve.rows, val_rows):
        return {}, {}  # only rank 0 reports
    timings = {
        "seconds_prepare": round(t_prep, 2),
        "seconds_train": round(t_train, 2),
        "steps_per_second": round(p.steps / t_train, 3) if t_train else None,
        "processes": d.world,
    }
    return result, timings
