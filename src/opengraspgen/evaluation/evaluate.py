"""The evaluation (docs/design.md §14): generate, score, SIMULATE on held-out test objects, and compare
three rankings of the same generated grasps; the same on a fixed sample of training objects, and
again after each grasp is corrected against its cloud.

The steps are stages of the DAG (dvc.yaml), each with its own folder under data/evaluate/<group>:
`evaluate_sample` (step 1, `sample_group`), `evaluate_refine` (the refinement of point 6,
`refine_group`), `evaluate_simulate` (step 2: the `resimulate` stage itself, on the generated and
on the refined grasps) and `evaluate` (steps 3-8, `score_evaluation`). A variant of the
evaluation (another noise scale, filter or refinement) is a params change that DVC reruns from
the step it touches: `dvc exp run -S evaluate.noise_scale=0.25`.

1. The generator samples `grasps_per_cloud` grasps per test object from a complete and from a
   partial cloud (`sample_on_generator.run_sampling`, same code as the training-side stage).
2. Every grasp is shake-tested by the labelling simulator (the `resimulate` stage; the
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
   first ranking wins). Also: `collision_share` and `no_contact_share` (simulated outcomes) and
   `axis/...`, the closing- and approach-axis errors to the positives whose TCP is within
   `trans_radius` (`metrics.axis_errors`), overall and `axis/near_pi/...` for the grasps whose
   generator rotation lies within `near_pi` of the axis-angle cut |omega| = pi.
5. The same metrics after the deploy-time cloud filter (`opengraspgen.deploy.cloud_filter`: grasps the
   observed cloud shows colliding or empty are dropped before ranking), as `filtered/...` and
   `filtered/ycb/...`, with `filtered/kept_fraction` (share of generated grasps kept) and
   `filtered/units_without_grasps`. The unfiltered keys are the paper's comparison; the filtered
   ones are what a robot running `make infer` with the filter would see.
6. `refined/...`: every generated grasp corrected against the cloud it was sampled from
   (`opengraspgen.deploy.refine`: centred between the pads, backed off until the open gripper clears the
   cloud), simulated again and ranked again (the discriminators score the refined poses; the
   generator's score is that of the grasp before refinement). `refined/filtered/...` is what a
   robot would see with refinement and then the filter; `filter_then_refine/...` the other
   order: the grasps the filter keeps on the raw cloud, each refined (their simulated refined
   outcome; no extra simulation), with `filter_then_refine/kept_fraction`.
7. `fit/...`, `fit/refined/...` and `fit/filter_then_refine/...`: steps 1-6 on `fit_objects` training objects the generator
   was trained on (a seeded sample, its validation objects excluded), so that fitting can be told
   apart from generalising. Fewer keys there: no per-kind or ycb subsets, no intervals.
8. `floors/...` and `fit/floors/...`: what a perfect generator would score against the same
   objects' labels (`opengraspgen.labels.floors`: grasps drawn from the labels themselves, scored
   against the other contact pairs): the closing-axis floor (`floors/closing_err_median_deg`,
   the median below which only memorising the labelled pairs gets), and the coverage ceiling and
   error floors of `grasps_per_cloud` such grasps (`floors/oracle/...`). They depend on the
   labels only: where a bar lies beyond them, the labels, not the generator, set the limit.

9. `baseline/...`: the classical baseline on the test objects (stage `evaluate_baseline`,
   `opengraspgen.evaluation.baseline`): antipodal pairs sampled on the same clouds with no learned
   model, ranked by their antipodal quality, the same filter, simulated by the same stage;
   `baseline/versus/...` the generator (on-generator ranking) minus the baseline, paired by unit;
   `baseline/mesh_antipodal/...` the labeller's own mesh-sampled candidates' hold rate.

10. `table/...`: the test objects again, each resting on a table in its stable pose
   (`opengraspgen.evaluation.table`, group `table`): clouds rendered with the table in view,
   the generator's grasps on them, simulated by the same stage, and a grasp whose open gripper
   or last approach reaches below the table top failed as an initial collision
   (`table/table_collision_share`). Its `filtered/...` keys drop, before ranking, what the
   cloud filter and the scene filter of `infer --scene` (`deploy.scene`, against the table and
   object points the camera saw) drop: what a robot picking from a table would be handed.

Intervals (`opengraspgen.evaluation.intervals`): on the test objects' subsets, 95 % bootstrap
intervals over units of the success rate and of each ranking's top-10 precision and coverage.

The curves (reports/evaluate/curves) are those of the test objects, unrefined."""

from __future__ import annotations

import dataclasses
import json
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from opengraspgen import metrics, shards
from opengraspgen.deploy.cloud_filter import CloudFilterParams, filter_grasps
from opengraspgen.deploy.refine import RefineParams, refine_grasps
from opengraspgen.deploy.scene import scene_keep
from opengraspgen.distributed import Device, resolve_device
from opengraspgen.evaluation.baseline import baseline_metrics, versus_generator
from opengraspgen.evaluation.clouds import cloud_points, unit_cloud
from opengraspgen.evaluation.intervals import headline_intervals
from opengraspgen.evaluation.table import table_cloud, table_collisions, unit_table
from opengraspgen.grippers import GripperDescription
from opengraspgen.io import derive_seed, replace_dir
from opengraspgen.labels.floors import floors
from opengraspgen.learning.dataset import load_objects
from opengraspgen.learning.sample_on_generator import (
    CloudKind,
    SampleParams,
    cloud_layout,
    object_cloud,
    run_sampling,
    unsimulated_table,
)
from opengraspgen.model.checkpoint import read_info
from opengraspgen.model.discriminator import load_discriminator
from opengraspgen.model.state import poses_to_state
from opengraspgen.objects.manifest import read_manifest
from opengraspgen.outcomes import Outcome
from opengraspgen.pointcloud import CloudParams
from opengraspgen.se3 import rotation_angle
from opengraspgen.shards import list_shards, object_id_of, poses_of, read_shard
from opengraspgen.sim import SimParams

RANKINGS = ("on_generator", "offline", "no_discriminator", "random", "oracle")


@torch.no_grad()
def discriminator_scores(model, kappa: float, ex, poses: np.ndarray, device) -> np.ndarray:
    """Success probabilities of poses (mesh frame) on a prepared cloud `ex` (views.Example)."""
    x = torch.from_numpy(poses_to_state(ex.to_cloud[None] @ poses, kappa)).to(device)
    return model.score(torch.from_numpy(ex.points)[None].to(device), x).cpu().numpy()


def _subset(objects: list, rankings: dict, keeps: list[np.ndarray]) -> tuple[list, dict]:
    """The evaluation units restricted to the grasps each keep mask (G,) keeps."""
    objs = [
        metrics.ObjectEval(o.object_id, o.poses[k], o.success[k], o.gt_positives)
        for o, k in zip(objects, keeps)
    ]
    return objs, {n: [s[k] for s, k in zip(v, keeps)] for n, v in rankings.items()}


GROUPS = (("test", ""), ("fit", "fit/"))  # (work sub-folder, metrics prefix)
VARIANTS = (("raw", ""), ("refined", "refined/"))  # generated as is; corrected by `refine`
BASELINE = "baseline"  # the test group's classical grasps (evaluation.baseline), not ranked
TABLE = "table"  # the test objects resting on a table (evaluation.table): raw grasps only
WORK = Path("data/evaluate")  # the evaluation's folder in the DAG: WORK/<group>[/refined]/...


def step_dir(group: str, variant: str = "raw", work: Path = WORK) -> Path:
    """Where one group's (and variant's) steps write: work/<group> for the grasps as generated,
    work/<group>/refined for the refined ones, work/test/baseline for the classical baseline's,
    work/table for the objects on the table (each holds generated/ and simulated/)."""
    if group == TABLE and variant == "raw":
        return work / group
    if group not in dict(GROUPS) or variant not in (*dict(VARIANTS), BASELINE):
        raise ValueError(
            f"group must be test, fit or table and variant raw, refined or baseline (table: raw "
            f"only): {group}, {variant}"
        )
    return work / group if variant == "raw" else work / group / variant


@dataclass(frozen=True)
class EvaluateParams:
    """`evaluate:` section of params.yaml."""

    seed: int
    grasps_per_cloud: int  # generated grasps per object and cloud kind (official inference: 200)
    cloud_kinds: tuple[CloudKind, ...]
    score_draws: int  # noise draws per timestep of the generator's denoising score
    trans_radius: float  # m, coverage radius (docs/design.md §14: 1 cm), also of the axis errors
    rot_radius: float  # rad, extra angle bound of the rotation-aware coverage
    bootstrap: int  # resamples over evaluation units for the intervals
    workers: int  # simulation processes; 0 = all cores
    threads: int  # torch CPU threads; 0 = all cores
    device: Device  # cpu | cuda | auto (a GPU when there is one)
    cloud_filter: CloudFilterParams  # the deploy-time filter behind the filtered/... keys
    fit_objects: int  # training objects (not validation ones) evaluated too: fit/... keys; 0 = none
    near_pi: float  # rad: axis errors of grasps whose generator state has |omega| > pi - near_pi
    refine: RefineParams  # the correction behind the refined/... keys (opengraspgen.deploy.refine)
    noise_scale: float = 1.0  # the generator's reverse-step noise x this (GraspGenerator.sample)
    sample_steps: int = (
        0  # at most this many reverse steps, the trained T's evenly spaced (0 = all)
    )

    def validate(self) -> None:
        if self.workers < 0:
            raise ValueError(f"workers must be >= 0 (0 = all cores), got {self.workers}")
        if self.fit_objects < 0:
            raise ValueError(f"fit_objects must be >= 0, got {self.fit_objects}")
        if not 0 < self.near_pi < math.pi:
            raise ValueError(f"near_pi must be in (0, pi) rad, got {self.near_pi}")
        if not 0.0 <= self.noise_scale <= 1.0:
            raise ValueError(f"noise_scale must be in [0, 1], got {self.noise_scale}")
        if self.sample_steps < 0:
            raise ValueError(f"sample_steps must be >= 0 (0 = all T), got {self.sample_steps}")


@dataclass
class Unit:
    """One evaluation unit: the simulated generated grasps of one object and cloud kind."""

    object_id: str
    kind: str
    source: str  # the object's source (ycb, procedural, ...)
    poses: np.ndarray  # (G, 4, 4) mesh frame
    outcome: np.ndarray  # (G,) int8 simulated outcome codes
    gen_score: np.ndarray  # (G,) the generator's denoising score of the (unrefined) grasp
    gt: np.ndarray  # (P, 4, 4) the object's offline positives
    ex: object  # views.Example: the cloud the generator sampled from
    scene: np.ndarray | None = None  # (M, 3) mesh frame: what the camera saw around (table units)
    table_hit: np.ndarray | None = None  # (G,) bool: reaches below the table top (table units)

    @property
    def success(self) -> np.ndarray:
        return self.outcome == int(Outcome.HELD)


def fit_sample(objects_dir: Path, offline_dir: Path, generator_dir: Path, n: int, seed: int):
    """A fixed, seeded sample of n train-split objects the generator trained on (its validation
    objects excluded), sorted by id, with their offline grasps."""
    if n == 0:
        return []
    val = set(read_info(generator_dir, "generator").val_objects or ())
    ids = sorted(r.id for r in read_manifest(objects_dir) if r.ok and r.split == "train")
    ids = [i for i in ids if i not in val]
    rng = np.random.default_rng(derive_seed(seed, "fit"))
    chosen = set(rng.choice(ids, size=min(n, len(ids)), replace=False).tolist()) if ids else set()
    objs = load_objects(objects_dir, {"offline": offline_dir}, ("train",))
    return [o for o in objs if o.id in chosen]


def write_refined(
    gen_dir: Path,
    out_dir: Path,
    objs: dict,
    clouds: CloudParams,
    kappa: float,
    gripper: GripperDescription,
    p: EvaluateParams,
) -> dict:
    """The generated shards of gen_dir with every grasp corrected against the cloud it was sampled
    from (`refine_grasps`), into out_dir (owned); returns the share cleared and the mean moves."""
    with replace_dir(out_dir, "evaluate_refine", shards.SHARD_FILES) as staging:
        moves = {"clear": [], "backoff": [], "shift": []}
        for path in list_shards(gen_dir):
            oid = object_id_of(path)
            table, meta = read_shard(path)
            poses = poses_of(table).copy()
            for kind, rows in cloud_layout(meta):
                ex = unit_cloud(objs[oid], kind, clouds, kappa, p.seed)
                r = refine_grasps(cloud_points(ex, kappa), poses[rows], gripper, p.refine)
                poses[rows] = r.poses
                for k, acc in moves.items():
                    acc.append(getattr(r, k))
            scores = table.column("score").to_numpy(zero_copy_only=False)
            shards.write_shard(staging / path.name, unsimulated_table(oid, poses, scores), meta)
    if not moves["clear"]:  # no object in the group (fit_objects: 0)
        return {}
    return {
        "clear_fraction": float(np.concatenate(moves["clear"]).mean()),
        "backoff_mean_m": float(np.concatenate(moves["backoff"]).mean()),
        "shift_abs_mean_m": float(np.abs(np.concatenate(moves["shift"])).mean()),
    }


def load_units(
    sim_dir: Path,
    objs: dict,
    clouds: CloudParams,
    kappa: float,
    seed: int,
    on_table: GripperDescription | None = None,
) -> list[Unit]:
    """The evaluation units of the simulated shards in sim_dir, for the objects of objs. With a
    gripper as `on_table`, they are the objects on the table (`evaluation.table`): each unit's
    cloud and scene are its table unit's, and a grasp whose open gripper (of that gripper)
    reaches below the table top fails as an initial collision."""
    units = []
    for path in list_shards(sim_dir):
        oid = object_id_of(path)
        if oid not in objs:
            continue
        table, meta = read_shard(path)
        poses = poses_of(table)
        outcome = table.column("outcome").to_numpy(zero_copy_only=False)
        score = table.column("score").to_numpy(zero_copy_only=False).astype(np.float64)
        o = objs[oid]
        for kind, rows in cloud_layout(meta):
            out, scene, hit = outcome[rows], None, None
            if on_table is None:
                ex = unit_cloud(o, kind, clouds, kappa, seed)
            else:
                t = unit_table(o, kind, clouds, kappa, seed)
                ex, scene, hit = t.ex, t.scene, table_collisions(poses[rows], t.pose, on_table)
                out = np.where(hit, int(Outcome.INITIAL_COLLISION), out).astype(outcome.dtype)
            units.append(
                Unit(
                    oid,
                    kind,
                    o.record.source,
                    poses[rows],
                    out,
                    score[rows],
                    o.positives(),
                    ex,
                    scene,
                    hit,
                )
            )
    return units


def rank_units(
    units: list[Unit], discs: dict, kappa: float, device, p: EvaluateParams, gripper, filtered: bool
):
    """(ObjectEvals, rankings {name: [scores per unit]}, cloud-filter keep masks of the units;
    no masks unless `filtered`)."""
    objects, rankings, keeps = [], {r: [] for r in RANKINGS}, []
    for u in units:
        objects.append(metrics.ObjectEval(f"{u.object_id}:{u.kind}", u.poses, u.success, u.gt))
        for name in ("on_generator", "offline"):
            s = discriminator_scores(discs[name][0], kappa, u.ex, u.poses, device)
            rankings[name].append(s.astype(np.float64))
        rankings["no_discriminator"].append(u.gen_score)
        rankings["random"].append(
            np.random.default_rng(derive_seed(p.seed, "random", u.object_id, u.kind)).random(
                len(u.poses)
            )
        )
        rankings["oracle"].append(u.success.astype(np.float64))
        if filtered:
            keep = filter_grasps(cloud_points(u.ex, kappa), u.poses, gripper, p.cloud_filter).keep
            if u.scene is not None:  # a table unit: also the scene filter of `infer --scene`
                keep &= scene_keep(u.scene, u.poses, gripper)
            keeps.append(keep)
    return objects, rankings, keeps


def axis_metrics(units: list[Unit], kappa: float, gripper, p: EvaluateParams) -> dict[str, float]:
    """Closing/approach-axis errors to the near positives (metrics.axis_errors), pooled over the
    units, overall and for the grasps whose generator state lies near the |omega| = pi cut."""
    if gripper.symmetry == "axial" or not units:
        return {}
    tcp = np.asarray(gripper.grasp_center, dtype=np.float64)
    closing, approach, near_pi = [], [], []
    for u in units:
        c, a = metrics.axis_errors(u.poses, u.gt, tcp, p.trans_radius)
        closing.append(c)
        approach.append(a)
        # the rotation the generator produced: the grasp in the cloud frame it sampled in
        omega = rotation_angle(u.ex.to_cloud[None, :3, :3] @ u.poses[:, :3, :3])
        near_pi.append(omega > math.pi - p.near_pi)
    summary = metrics.axis_error_summary(
        np.concatenate(closing), np.concatenate(approach), {"near_pi": np.concatenate(near_pi)}
    )
    return {f"axis/{k}": v for k, v in summary.items()}


def set_metrics(
    units: list[Unit],
    discs: dict,
    kappa: float,
    device,
    p: EvaluateParams,
    gripper,
    full: bool,
    filtered: bool = True,
):
    """The metrics of one set of units, unprefixed: the rankings' summaries on every subset
    (`full`: also per cloud kind, ycb/ and the bootstrap intervals; `filtered`: also filtered/
    and, if `full`, filtered/ycb/), the outcome shares and the axis errors. Returns (metrics,
    ObjectEvals, rankings, cloud-filter keep masks per unit (empty unless `filtered`))."""
    objects, rankings, keeps = rank_units(units, discs, kappa, device, p, gripper, filtered)
    every = np.ones(len(units), bool)
    is_ycb = np.array([u.source == "ycb" for u in units])
    subsets = {"": (every, objects, rankings)}
    if full:
        subsets.update(
            {
                f"{k}/": (np.array([u.kind == k for u in units]), objects, rankings)
                for k in p.cloud_kinds
            }
        )
        subsets["ycb/"] = (is_ycb, objects, rankings)
    if filtered:
        f_objects, f_rankings = _subset(objects, rankings, keeps)
        subsets["filtered/"] = (every, f_objects, f_rankings)
        if full:
            subsets["filtered/ycb/"] = (is_ycb, f_objects, f_rankings)
    out: dict[str, float] = {}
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
        if full:
            iv = headline_intervals(objs, rk, p.bootstrap, p.seed, p.trans_radius, gripper.symmetry)
            out.update({prefix + k: v for k, v in iv.items()})
        if prefix.startswith("filtered/"):
            kept = np.concatenate([k for k, m in zip(keeps, mask) if m])
            out[prefix + "kept_fraction"] = float(kept.mean()) if len(kept) else math.nan
            out[prefix + "units_without_grasps"] = float(
                sum(not k.any() for k, m in zip(keeps, mask) if m)
            )
    outcome = np.concatenate([u.outcome for u in units])
    for key, code in (
        ("collision_share", Outcome.INITIAL_COLLISION),
        ("no_contact_share", Outcome.NO_CONTACT),
    ):
        out[key] = float((outcome == int(code)).mean()) if len(outcome) else math.nan
    out.update(axis_metrics(units, kappa, gripper, p))
    if full:
        out.update(_intervals(objects, rankings, p))
    return out, objects, rankings, keeps


def filter_then_refine(
    raw: list[Unit], refined: list[Unit], raw_keeps: list[np.ndarray]
) -> tuple[list[Unit], float]:
    """The refined units restricted to the grasps the cloud filter kept on the raw units
    (`raw_keeps`, from set_metrics: the filter decides *before* refinement; refinement is per
    grasp, so grasp i of a refined unit is grasp i of the raw one), and the share of grasps kept."""
    out = []
    for u, r, k in zip(raw, refined, raw_keeps, strict=True):
        if (u.object_id, u.kind, len(u.poses)) != (r.object_id, r.kind, len(r.poses)):
            raise ValueError(f"refined unit {r.object_id}:{r.kind} does not match the raw one")
        out.append(
            dataclasses.replace(r, poses=r.poses[k], outcome=r.outcome[k], gen_score=r.gen_score[k])
        )
    return out, float(np.concatenate(raw_keeps).mean()) if raw_keeps else float("nan")


def _intervals(objects: list, rankings: dict, p: EvaluateParams) -> dict[str, float]:
    """Bootstrap intervals of each ranking's AUC and of the AUC differences the paper compares."""
    out = {}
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
    return out


def evaluation_objects(
    objects_dir: Path, offline_dir: Path, generator_dir: Path, p: EvaluateParams
) -> dict[str, dict]:
    """The evaluation's groups of objects, each {id: object}: "test", the labelled objects of
    the test split, "fit", `fit_objects` training objects (`fit_sample`), and "table", the test
    objects again (resting on a table: `evaluation.table`)."""
    test = {o.id: o for o in load_objects(objects_dir, {"offline": offline_dir}, ("test",))}
    if not test:
        raise ValueError(f"{offline_dir}: no labelled test-split object to evaluate on")
    fit = fit_sample(objects_dir, offline_dir, generator_dir, p.fit_objects, p.seed)
    return {"test": test, "fit": {o.id: o for o in fit}, TABLE: test}


def sample_group(
    group: str,
    *,
    objects_dir: Path,
    offline_dir: Path,
    generator_dir: Path,
    out_dir: Path,
    clouds: CloudParams,
    gripper: GripperDescription,
    sim: SimParams,
    p: EvaluateParams,
    progress: bool = True,
) -> dict:
    """Step 1 (stage `evaluate_sample`): `grasps_per_cloud` generated grasps per object of the
    group and cloud kind, into out_dir (`sample_on_generator.run_sampling`, the training side's
    code); returns its report."""
    p.validate()
    objs = evaluation_objects(objects_dir, offline_dir, generator_dir, p)[group]
    sp = SampleParams(
        p.seed,
        p.grasps_per_cloud,
        p.cloud_kinds,
        p.score_draws,
        p.threads,
        p.device,
        p.noise_scale,
        p.sample_steps,
    )
    return run_sampling(
        records=[o.record for o in objs.values()],
        objects_dir=objects_dir,
        generator_dir=generator_dir,
        out_dir=out_dir,
        clouds=clouds,
        gripper=gripper,
        sim=sim,
        p=sp,
        progress=progress,
        cloud=table_cloud if group == TABLE else object_cloud,
    )


def refine_group(
    group: str,
    *,
    grasps_dir: Path,
    out_dir: Path,
    objects_dir: Path,
    offline_dir: Path,
    generator_dir: Path,
    clouds: CloudParams,
    gripper: GripperDescription,
    p: EvaluateParams,
) -> dict:
    """Step 2 (stage `evaluate_refine`): every generated grasp of grasps_dir corrected against the
    cloud it was sampled from, into out_dir (`write_refined`); returns the refinement's report.
    Step 3 is the `resimulate` stage itself, on the generated and on the refined grasps."""
    p.validate()
    objs = evaluation_objects(objects_dir, offline_dir, generator_dir, p)[group]
    kappa = read_info(generator_dir, "generator").kappa
    return write_refined(grasps_dir, out_dir, objs, clouds, kappa, gripper, p)


def _read_json(path: Path) -> dict:
    if not path.is_file():
        raise FileNotFoundError(f"{path}: not found (run the evaluation's earlier stages)")
    return json.loads(path.read_text())


def floor_metrics(objs, gripper: GripperDescription, p: EvaluateParams) -> dict[str, float]:
    """`floors/...`: what a perfect generator of `grasps_per_cloud` grasps would score against
    these objects' labels (`label_floors.floors`), beside the generator's own numbers."""
    tcp = np.asarray(gripper.grasp_center, dtype=np.float64)
    f = floors(list(objs), tcp, gripper.symmetry, p.grasps_per_cloud, p.seed, p.trans_radius)
    if not f["objects"]:
        return {}
    oracle = f["oracle_sampler"]
    out = {
        "floors/closing_err_median_deg": f["leave_pair_out"]["closing_err_median_deg"],
        "floors/oracle/coverage": oracle["coverage"],
        "floors/oracle/trans_err_cm": oracle["trans_err_cm"],
        "floors/oracle/rot_err_rad": oracle["rot_err_rad"],
        "floors/oracle/closing_err_median_deg": oracle["closing_err_median_deg"],
    }
    return {k: math.nan if v is None else float(v) for k, v in out.items()}


def _baseline(work_dir: Path, objs: dict, clouds, kappa, gripper, p, report: dict, paired) -> dict:
    """The `baseline/...` keys of the test group's classical grasps (`evaluation.baseline`), the
    same cloud filter applied, and the generator against them on the same units (`paired`: see
    `baseline.versus_generator`); their sampling and simulation reports into report["test"]."""
    bdir = step_dir("test", BASELINE, work_dir)
    report["test"]["baseline"] = {
        "sampling": _read_json(bdir / "report.json"),
        "simulation": _read_json(bdir / "simulation.json"),
    }
    units = load_units(bdir / "simulated", objs, clouds, kappa, p.seed)
    keeps = [
        filter_grasps(cloud_points(u.ex, kappa), u.poses, gripper, p.cloud_filter).keep
        for u in units
    ]
    return {
        **baseline_metrics(units, objs, gripper, p, keeps),
        **versus_generator(units, keeps, paired, p),
    }


def _table(work_dir: Path, objs: dict, discs, kappa, device, clouds, gripper, p, report) -> dict:
    """The `table/...` keys: the simulated grasps of the objects on the table, ranked and scored
    as the test group's (the filtered ones also through the scene filter), and the share of
    grasps that reached below the table top; its simulation report into report["table"]."""
    tdir = step_dir(TABLE, "raw", work_dir)
    report[TABLE] = {"simulation": _read_json(tdir / "simulation.json")}
    units = load_units(tdir / "simulated", objs, clouds, kappa, p.seed, on_table=gripper)
    m, _, _, _ = set_metrics(units, discs, kappa, device, p, gripper, True)
    hits = np.concatenate([u.table_hit for u in units])
    m["table_collision_share"] = float(hits.mean()) if len(hits) else math.nan
    report["n_units"][TABLE] = len(units)
    return {f"{TABLE}/{k}": v for k, v in m.items()}


def score_evaluation(
    *,
    objects_dir: Path,
    offline_dir: Path,
    generator_dir: Path,
    disc_dirs: dict[str, Path],
    work_dir: Path,
    clouds: CloudParams,
    gripper: GripperDescription,
    p: EvaluateParams,
) -> tuple[dict, list[dict], dict]:
    """Step 4 (stage `evaluate`): rank and score the simulated grasps of the earlier steps, which
    work_dir holds per group (test, fit): generated/, simulated/ and simulation.json, and
    refined/{generated,simulated}/, refined/report.json and refined/simulation.json. Returns
    (metrics, curve points for the plot, report)."""
    p.validate()
    groups = evaluation_objects(objects_dir, offline_dir, generator_dir, p)
    device = resolve_device(p.device)
    discs = {name: load_discriminator(d, device) for name, d in disc_dirs.items()}
    kappas = {info.kappa for _, info in discs.values()}
    kappas.add(read_info(generator_dir, "generator").kappa)
    if len(kappas) != 1:
        raise ValueError(
            f"the generator and the discriminators were trained with different kappa: {sorted(kappas)}"
        )
    kappa = kappas.pop()
    out: dict[str, float] = {}
    report: dict = {"objects": {}, "n_units": {}}
    for group, gprefix in GROUPS:
        objs = groups[group]
        if not objs:
            continue
        dirs = {variant: step_dir(group, variant, work_dir) for variant, _ in VARIANTS}
        report[group] = {
            "refine": _read_json(dirs["refined"] / "report.json"),
            "simulation": {v: _read_json(d / "simulation.json") for v, d in dirs.items()},
        }
        loaded, keeps = {}, {}
        for variant, vprefix in VARIANTS:
            sim_dir = dirs[variant] / "simulated"
            units = loaded[variant] = load_units(sim_dir, objs, clouds, kappa, p.seed)
            m, objects, rankings, keeps[variant] = set_metrics(
                units, discs, kappa, device, p, gripper, group == "test"
            )
            out.update({gprefix + vprefix + k: v for k, v in m.items()})
            if group == "test" and variant == "raw":
                curves = metrics.ranking_curves(objects, rankings, trans_radius=p.trans_radius)
                paired = {
                    (u.object_id, u.kind): (u.success, s, k)
                    for u, s, k in zip(units, rankings["on_generator"], keeps[variant])
                }
        both, kept = filter_then_refine(loaded["raw"], loaded["refined"], keeps["raw"])
        m, _, _, _ = set_metrics(
            both, discs, kappa, device, p, gripper, group == "test", filtered=False
        )
        prefix = gprefix + "filter_then_refine/"
        out.update({prefix + k: v for k, v in m.items()})
        out[prefix + "kept_fraction"] = kept
        out.update({gprefix + k: v for k, v in floor_metrics(objs.values(), gripper, p).items()})
        if group == "test":
            out.update(_baseline(work_dir, objs, clouds, kappa, gripper, p, report, paired))
        report["objects"][group], report["n_units"][group] = sorted(objs), len(units)
    if groups[TABLE]:
        out.update(
            _table(work_dir, groups[TABLE], discs, kappa, device, clouds, gripper, p, report)
        )
    clean = {k: (round(v, 6) if math.isfinite(v) else None) for k, v in out.items()}
    first = list_shards(work_dir / "test" / "generated")[0]
    report["generator"] = shards.read_shard_meta(first).get("generator")
    return clean, metrics.curve_points(curves), report
