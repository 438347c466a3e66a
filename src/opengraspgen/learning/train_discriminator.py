"""Training the grasp discriminator (docs/design.md §13) on offline and on-generator labelled grasps.

The object encoder is the trained generator's, frozen (the paper's design). A frozen encoder maps a
given augmented cloud to a fixed embedding, so the embeddings of `embed_views` augmented clouds per
object (complete or partial, random rotation, outliers) are computed once; every step then draws
grasps, gives each one of its object's cached clouds and moves the grasp into that cloud's frame.
A step is an MLP pass over the batch, which is what makes CPU training take minutes.

Batch mix (official): 25 % on-generator positives, 25 % on-generator negatives, 25 % offline
positives, 24 % offline negatives, 1 % free-space negatives (random poses away from the object).
The `offline` variant - the ablation baseline - has no on-generator data: 50 / 49 / 1. Loss: BCE,
optionally averaged over the hardest `hard_mining_keep` share of the batch (official: 75 %).

With `local_geometry` (`model.local_geometry`), the bank also keeps each cached cloud thinned to
the points the local feature searches, and every grasp reads the points nearest its TCP.

Validation objects are the generator's (stored in its checkpoint); validation reports ROC AUC and
accuracy on their offline and on-generator grasps from a fixed complete cloud.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

import numpy as np
import torch
from scipy.stats import rankdata
from tqdm import tqdm

from opengraspgen import distributed as ddp
from opengraspgen.config import to_dict
from opengraspgen.grippers import GripperDescription
from opengraspgen.io import derive_seed, finite_or_none
from opengraspgen.learning.dataset import ObjectGrasps, load_objects
from opengraspgen.learning.training import LossCurve, cosine_lr, due, finish, optimizer_step
from opengraspgen.learning.views import build_views, make_example, validation_example
from opengraspgen.model.checkpoint import CheckpointInfo, load_generator
from opengraspgen.model.discriminator import Context, DiscriminatorConfig, GraspDiscriminator
from opengraspgen.model.local_geometry import LocalGeometryParams, thin
from opengraspgen.model.state import poses_to_state
from opengraspgen.pointcloud import CloudParams
from opengraspgen.se3 import make_pose, random_rotations

Variant = Literal["on_generator", "offline"]
CATEGORIES = ("on_generator_pos", "on_generator_neg", "offline_pos", "offline_neg", "free_space")


@dataclass(frozen=True)
class BatchMix:
    on_generator_pos: float
    on_generator_neg: float
    offline_pos: float
    offline_neg: float
    free_space: float

    def validate(self) -> None:
        v = [getattr(self, c) for c in CATEGORIES]
        if min(v) < 0 or not math.isclose(sum(v), 1.0, abs_tol=1e-6):
            raise ValueError(f"batch mix shares must be >= 0 and sum to 1, got {v}")


@dataclass(frozen=True)
class TrainDiscriminatorParams:
    """`train_discriminator:` section of params.yaml."""

    seed: int
    steps: int
    batch_grasps: int  # grasps per GLOBAL batch (split across DDP processes)
    lr: float  # AdamW peak learning rate, per global batch
    weight_decay: float
    warmup_steps: int
    lr_final_fraction: float
    grad_clip: float  # 0 = off
    hard_mining_keep: (
        float  # BCE averaged over the hardest share of the batch (1.0 = plain BCE; official 0.75)
    )
    mix_on_generator: BatchMix  # the on-generator discriminator's batch mix
    mix_offline: BatchMix  # the offline-only baseline's batch mix (no on-generator shares)
    embed_views: int  # augmented clouds per object whose frozen embeddings are cached
    free_space_margin: tuple[
        float, float
    ]  # m, free-space TCPs lie this far beyond the object's radius
    hidden: int  # discriminator MLP width
    fourier_bands: int  # Fourier features of the grasp state (0 = raw state)
    n_res_blocks: int
    local_geometry: LocalGeometryParams
    val_every: int
    log_every: int
    threads: int  # torch CPU threads; 0 = all cores
    device: ddp.Device  # cpu | cuda | auto (a GPU when there is one)

    def validate(self) -> None:
        if not 0 < self.hard_mining_keep <= 1:
            raise ValueError(f"hard_mining_keep must be in (0, 1], got {self.hard_mining_keep}")
        if self.mix_offline.on_generator_pos or self.mix_offline.on_generator_neg:
            raise ValueError("mix_offline must not use on-generator grasps")


@dataclass
class Pools:
    """Every training grasp of one category: object index and pose (mesh frame)."""

    obj: np.ndarray  # (n,) int
    poses: np.ndarray  # (n, 4, 4)


def build_pools(objs: list[ObjectGrasps]) -> dict[str, Pools]:
    pools = {}
    for cat in CATEGORIES[:4]:
        source, kind = cat.rsplit("_", 1)
        idx, poses = [], []
        for i, o in enumerate(objs):
            p = o.positives(source) if kind == "pos" else o.negatives(source)
            idx.append(np.full(len(p), i))
            poses.append(p)
        pools[cat] = Pools(
            np.concatenate(idx).astype(int), np.concatenate(poses) if poses else np.zeros((0, 4, 4))
        )
    return pools


@dataclass
class EmbeddingBank:
    emb: torch.Tensor  # (O, K, D) frozen encoder embeddings
    to_cloud: np.ndarray  # (O, K, 4, 4) mesh -> cloud frame of each cached cloud
    radius: np.ndarray  # (O, K) cloud radius (m) about its mean
    near: torch.Tensor | None = None  # (O, K, M, 3) the clouds thinned for the local geometry

    def context(self, o: np.ndarray, v: np.ndarray) -> Context:
        """The discriminator's input for cached clouds (o, v) of a batch."""
        return Context(self.emb, self.near)[o, v]


@torch.no_grad()
def build_bank(
    encoder: torch.nn.Module,
    objs: list[ObjectGrasps],
    clouds: CloudParams,
    kappa: float,
    k: int,
    seed: int,
    device: torch.device,
    progress: bool,
    near_points: int | None = None,
) -> EmbeddingBank:
    """`k` augmented clouds per object, their embeddings and frames (and, with `near_points`,
    each thinned to that many points for the local geometry)."""
    embs, tcs, rads, near = [], [], [], []
    for o in tqdm(objs, desc="embed clouds", disable=not progress, unit="obj"):
        views = build_views(o.mesh, clouds, max(1, k // 2), derive_seed(seed, "views", o.id))
        pts, tc, rad = [], [], []
        for j in range(k):
            rng = np.random.default_rng(derive_seed(seed, "bank", o.id, j))
            partial = len(views) > 1 and rng.random() < clouds.partial_fraction
            v = views[1 + int(rng.integers(len(views) - 1))] if partial else views[0]
            ex = make_example(v, clouds, kappa, rng, augment=True)
            pts.append(ex.points)
            tc.append(ex.to_cloud)
            rad.append(float(np.linalg.norm(ex.points, axis=1).max() / kappa))
        clouds_k = torch.from_numpy(np.stack(pts)).to(device)
        embs.append(encoder(clouds_k))
        tcs.append(np.stack(tc))
        rads.append(rad)
        if near_points:
            near.append(thin(clouds_k, near_points))
    return EmbeddingBank(
        torch.stack(embs), np.stack(tcs), np.asarray(rads), torch.stack(near) if near else None
    )


def free_space_states(
    n: int, bank: EmbeddingBank, margin: tuple[float, float], kappa: float, rng: np.random.Generator
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """n random grasps whose TCP region is away from the object: (obj, view, states)."""
    o = rng.integers(bank.emb.shape[0], size=n)
    v = rng.integers(bank.emb.shape[1], size=n)
    d = rng.normal(size=(n, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    t = d * (bank.radius[o, v] + rng.uniform(*margin, size=n))[:, None]
    poses = make_pose(random_rotations(n, rng), t)
    return o, v, poses_to_state(poses, kappa)


def draw_batch(
    pools: dict[str, Pools],
    mix: BatchMix,
    bank: EmbeddingBank,
    n: int,
    kappa: float,
    margin: tuple[float, float],
    rng: np.random.Generator,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(obj (n,), view (n,), states (n,6), labels (n,)) of one global batch."""
    shares = np.array([getattr(mix, c) for c in CATEGORIES])
    for i, c in enumerate(CATEGORIES[:4]):
        if len(pools[c].obj) == 0:
            shares[i] = 0.0
    shares = shares / shares.sum()
    counts = np.floor(shares * n).astype(int)
    counts[int(np.argmax(shares))] += n - counts.sum()
    objs, views, states, labels = [], [], [], []
    for c, m in zip(CATEGORIES, counts):
        if m == 0:
            continue
        if c == "free_space":
            o, v, x = free_space_states(m, bank, margin, kappa, rng)
            lab = np.zeros(m, np.float32)
        else:
            pool = pools[c]
            pick = rng.integers(len(pool.obj), size=m)
            o = pool.obj[pick]
            v = rng.integers(bank.emb.shape[1], size=m)
            x = poses_to_state(bank.to_cloud[o, v] @ pool.poses[pick], kappa)
            lab = np.full(m, 1.0 if c.endswith("pos") else 0.0, np.float32)
        objs.append(o)
        views.append(v)
        states.append(x)
        labels.append(lab)
    return (
        np.concatenate(objs),
        np.concatenate(views),
        np.concatenate(states),
        np.concatenate(labels),
    )


def bce(logits: torch.Tensor, labels: torch.Tensor, keep: float) -> torch.Tensor:
    loss = torch.nn.functional.binary_cross_entropy_with_logits(logits, labels, reduction="none")
    if keep < 1.0:
        loss = torch.topk(loss, max(1, int(round(keep * len(loss))))).values
    return loss.mean()


def roc_auc(scores: np.ndarray, labels: np.ndarray) -> float:
    """Area under the ROC curve (Mann-Whitney U); NaN when one class is missing."""
    pos, n_pos, n_neg = labels.astype(bool), int(labels.sum()), int((~labels.astype(bool)).sum())
    if n_pos == 0 or n_neg == 0:
        return float("nan")
    r = rankdata(scores)
    return float((r[pos].sum() - n_pos * (n_pos + 1) / 2) / (n_pos * n_neg))


@torch.no_grad()
def validate(
    model: GraspDiscriminator,
    val: list[ObjectGrasps],
    clouds: CloudParams,
    kappa: float,
    seed: int,
    device: torch.device,
) -> dict:
    scores, labels, sources = [], [], []
    for o in val:
        ex = validation_example(o.mesh, o.id, clouds, kappa, seed)
        ctx = model.context(torch.from_numpy(ex.points)[None].to(device))  # once per object
        for src in sorted(o.poses):
            x = torch.from_numpy(poses_to_state(ex.to_cloud[None] @ o.poses[src], kappa)).to(device)
            scores.append(model.score(ctx, x).cpu().numpy())
            labels.append(o.labels[src])
            sources += [src] * len(x)
    if not scores:
        return {}
    s, lab, src = np.concatenate(scores), np.concatenate(labels), np.array(sources)
    out = {"val_auc": roc_auc(s, lab), "val_accuracy": float(np.mean((s >= 0.5) == lab))}
    for name in ("offline", "on_generator"):
        m = src == name
        if m.any():
            out[f"val_auc_{name}"] = roc_auc(s[m], lab[m])
    return finite_or_none(out)


def train_discriminator(
    *,
    variant: Variant,
    objects_dir: Path,
    offline_dir: Path,
    on_generator_dir: Path | None,
    generator_dir: Path,
    clouds: CloudParams,
    gripper: GripperDescription,
    p: TrainDiscriminatorParams,
    out_dir: Path,
    plots_dir: Path,
    progress: bool = True,
) -> tuple[dict, dict]:
    t0 = time.perf_counter()
    d = ddp.setup(p.device)
    if p.threads:
        torch.set_num_threads(p.threads)
    generator, gcfg = load_generator(generator_dir, d.device)
    kappa = gcfg.kappa
    if gcfg.gripper != gripper.name:
        raise ValueError(
            f"{generator_dir}: the generator was trained for gripper {gcfg.gripper!r}, the "
            f"params name {gripper.name!r}"
        )
    local = p.local_geometry.config(gripper.grasp_center, kappa)
    dirs = {"offline": offline_dir}
    if variant == "on_generator":
        if on_generator_dir is None:
            raise ValueError("the on_generator variant needs the re-simulated on-generator shards")
        dirs["on_generator"] = on_generator_dir
    objs = load_objects(objects_dir, dirs, ("train",))
    val_ids = set(gcfg.val_objects or ())
    train = [o for o in objs if o.id not in val_ids]
    val = [o for o in objs if o.id in val_ids]
    pools = build_pools(train)
    if len(pools["offline_pos"].obj) == 0:
        raise ValueError(f"{offline_dir}: no positive offline grasp on the training objects")
    bank = build_bank(
        generator.encoder,
        train,
        clouds,
        kappa,
        p.embed_views,
        p.seed,
        d.device,
        progress and d.main,
        None if local is None else local.cloud_points,
    )
    torch.manual_seed(p.seed)
    cfg = DiscriminatorConfig(
        encoder=generator.cfg.encoder,
        hidden=p.hidden,
        n_res_blocks=p.n_res_blocks,
        fourier_bands=p.fourier_bands,
        local=local,
    )
    model = GraspDiscriminator(cfg, encoder=generator.encoder).to(d.device)
    net = ddp.wrap(model, d)
    opt = torch.optim.AdamW(
        [q for q in model.parameters() if q.requires_grad], lr=p.lr, weight_decay=p.weight_decay
    )
    mix = p.mix_on_generator if variant == "on_generator" else p.mix_offline
    t_prep = time.perf_counter() - t0
    curve, val_rows = LossCurve(p.log_every, p.steps), []
    bar = tqdm(
        range(p.steps),
        desc=f"train discriminator ({variant})",
        disable=not (progress and d.main),
        unit="step",
    )
    for step in bar:
        lr = cosine_lr(step, p.lr, p.steps, p.warmup_steps, p.lr_final_fraction)
        for g in opt.param_groups:
            g["lr"] = lr
        rng = np.random.default_rng(derive_seed(p.seed, "step", step))
        o, v, x, lab = draw_batch(pools, mix, bank, p.batch_grasps, kappa, p.free_space_margin, rng)
        mine = slice(d.rank, None, d.world)
        o, v, x, lab = o[mine], v[mine], x[mine], lab[mine]
        logits = net(
            bank.context(o, v),
            torch.arange(len(o), device=d.device),
            torch.from_numpy(x).to(d.device),
        )
        loss = bce(logits, torch.from_numpy(lab).to(d.device), p.hard_mining_keep)
        optimizer_step(opt, loss, model.parameters(), p.grad_clip)
        row = curve.add(step, ddp.mean_across(float(loss.item()), d), lr)
        if row:
            bar.set_postfix(loss=f"{row['loss']:.4f}")
        if d.main and val and due(step, p.val_every, p.steps):
            val_rows.append(
                {"step": step + 1, **validate(model, val, clouds, kappa, p.seed, d.device)}
            )
    t_train = time.perf_counter() - t0 - t_prep
    result = {
        "variant": variant,
        "final_loss": curve.rows[-1]["loss"],
        "n_train_objects": len(train),
        "n_val_objects": len(val),
        **{f"train_{c}": len(pools[c].obj) for c in CATEGORIES[:4]},
        **{k: val for k, val in (val_rows[-1] if val_rows else {}).items() if k != "step"},
    }
    info = CheckpointInfo(
        kappa, clouds.num_points, gcfg.gripper, to_dict(clouds), to_dict(p), variant=variant
    )
    if not finish(d, out_dir, "discriminator", model, cfg, info, plots_dir, curve.rows, val_rows):
        return {}, {}  # only rank 0 reports
    return result, {
        "seconds_prepare": round(t_prep, 2),
        "seconds_train": round(t_train, 2),
        "processes": d.world,
    }
