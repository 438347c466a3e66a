"""Grasps for one observed point cloud: the Python API behind `bench-infer` (and the inference CLI).

    predictor = GraspPredictor.load("data/train_generator", "data/train_discriminator/on_generator")
    result = predictor.predict(points)        # points (N, 3) in metres, any frame
    result.poses, result.scores               # best first, poses in the input frame

The discriminator reuses the generator's frozen encoder (docs/design.md §13), so the cloud is encoded once
and both networks share the embedding; scoring G grasps is then an MLP over G rows (memory grows
with G only). Steps: optional outlier removal (docs/design.md §15), resample to the model's point count,
centre and scale by kappa, sample (the reverse steps' noise scaled by `noise_scale`, default
`NOISE_SCALE`), map back to the input frame, optionally turn each grasp about
its approach until its jaws close along the cloud's normals (`align`, opengraspgen.deploy.align),
optionally correct each grasp against the cloud (`refine`, opengraspgen.deploy.refine: centred between
the pads, backed off until the open gripper clears the cloud), score, optionally drop the grasps the observed cloud shows
colliding or empty (`cloud_filter`, opengraspgen.deploy.cloud_filter), sort.

Bounded work: a cloud of more than `max_points` (MAX_POINTS_FACTOR x the encoder's point count)
is first down-sampled to that many at random (`downsample`, seeded: the same cloud and seed give
the same grasps), before the outlier removal, the cloud filter and every other step that grows
with the cloud; the networks only ever see `num_points` of them anyway. Outputs are checked: a
NaN / infinite pose or score is a CheckpointError naming the checkpoint (broken weights), never
a reply. `predict(..., cancelled=f)` polls f between the reverse-diffusion steps and the stages
and raises `Cancelled` once it is true (the server's timeouts stop the work, not only the reply).
"""

from __future__ import annotations

import contextlib
import threading
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from opengraspgen import pointcloud as pc
from opengraspgen.deploy.align import AlignParams, align_grasps
from opengraspgen.deploy.cloud_filter import CloudFilterParams, filter_grasps
from opengraspgen.deploy.cloud_io import MIN_POINTS, InputError, check_points
from opengraspgen.deploy.refine import RefineParams, refine_grasps
from opengraspgen.deploy.reverse import ReverseLoop, Scorer
from opengraspgen.deploy.scene import SceneParams, crop_scene, scene_keep
from opengraspgen.grippers.description import GripperDescription
from opengraspgen.learning.views import cloud_example, from_cloud
from opengraspgen.model.checkpoint import (
    CheckpointError,
    CheckpointInfo,
    load_generator,
)
from opengraspgen.model.discriminator import GraspDiscriminator, load_discriminator
from opengraspgen.model.generator import GraspGenerator
from opengraspgen.model.state import poses_to_state, state_to_poses

# The reverse steps' noise scale of inference unless told otherwise: the evaluate stage's
# `noise_scale` in params.yaml (a test holds them equal). 0.5 was chosen on the training objects
# (`make bench-sampling-noise`, docs/learning.md Lever 7); 1 is the DDPM sampler as trained.
NOISE_SCALE = 0.5
# At most this many reverse steps unless told otherwise (the trained T's timesteps evenly
# spaced): the evaluate stage's `sample_steps` (a test holds them equal).
SAMPLE_STEPS = 25
# A cloud is down-sampled to at most this many times the encoder's point count (32768 for
# 2048) before anything else. A segmented depth-camera view of an object (a few thousand to
# ~30 000 points) is left as it is; denser clouds keep enough points for the outlier filter (20
# neighbours within 1.4 cm on up to ~2 m^2 of surface) and for the cloud filter, while the k-NN
# filter and the cloud filter's (grasps x points) tests stay bounded: a 4 M-point cloud peaked
# at 12.6 GiB before (docs/serving.md, "What each fault gives").
MAX_POINTS_FACTOR = 16
# With a scene, the reverse steps at which the sampling is steered clear of it unless told
# otherwise (predict's guide_steps; `make bench-scene-guide`: of the 44 table units of the
# evaluation, 36 get 10 grasps instead of 16 with GraspGen's retries alone).
SCENE_GUIDE_STEPS = 3
# Grasps per cloud-filter call: the cancellation flag is read between these chunks.
FILTER_CHUNK = 256


class Phases:
    """Wall milliseconds of predict's phases into `out` (nothing when out is None): `mark(name)`
    closes the phase that began at the previous mark; `step` records one reverse step."""

    def __init__(self, out: dict | None):
        self.out, self.t0 = out, time.perf_counter()
        if out is not None:
            out["reverse_steps"] = []

    def mark(self, name: str) -> None:
        if self.out is not None:
            now = time.perf_counter()
            self.out[name] = self.out.get(name, 0.0) + (now - self.t0) * 1000
            self.t0 = now

    def step(self, t: int, seconds: float) -> None:
        if self.out is not None:
            self.out["reverse_steps"].append(seconds * 1000)


class Cancelled(Exception):
    """`predict` stopped because its `cancelled` callable said so (a server request timed out).
    Not a ValueError: it is no fault of the input."""


def downsample(points: np.ndarray, cap: int, seed: int) -> np.ndarray:
    """At most `cap` of the points: the cloud itself when it has no more, else `cap` distinct
    points drawn at random, kept in the file's order. The draw uses its own stream of `seed`, so
    the same cloud and seed give the same subset (and the same grasps) whatever ran before."""
    if len(points) <= cap:
        return points
    rng = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(0xD05,)))
    idx = np.sort(rng.choice(len(points), size=cap, replace=False))
    return points[idx]


# The `cancelled` callable of the predict running in this thread, read by the forward pre-hook
# on the generator's denoiser head (one call per reverse step). Thread-local: the server's
# workers share one predictor and each has its own deadline.
_active = threading.local()


def _cancel_hook(module, args) -> None:
    check = getattr(_active, "cancelled", None)
    if check is not None and check():
        raise Cancelled("cancelled during the reverse diffusion")


@contextlib.contextmanager
def _cancellable(cancelled: Callable[[], bool] | None) -> Iterator[None]:
    """Make `cancelled` the one the denoiser hook reads in this thread, for the block."""
    previous = getattr(_active, "cancelled", None)
    _active.cancelled = cancelled
    try:
        yield
    finally:
        _active.cancelled = previous


def _check(cancelled: Callable[[], bool] | None, where: str) -> None:
    if cancelled is not None and cancelled():
        raise Cancelled(f"cancelled {where}")


@dataclass
class Prediction:
    poses: np.ndarray  # (K, 4, 4) input frame, best first
    scores: np.ndarray  # (K,) discriminator success probabilities in [0, 1], descending
    points_used: int  # points left after outlier removal
    filtered_out: int = 0  # grasps the cloud filter dropped (before top_k / threshold)
    scene_dropped: int = 0  # grasps the scene check dropped besides (deploy.scene)


def _same_encoder(g: GraspGenerator, d: GraspDiscriminator) -> bool:
    gs, ds = g.encoder.state_dict(), d.encoder.state_dict()
    return gs.keys() == ds.keys() and all(torch.equal(gs[k], ds[k]) for k in gs)


class GraspPredictor:
    def __init__(
        self,
        generator: GraspGenerator,
        gcfg: CheckpointInfo,
        disc: GraspDiscriminator,
        dcfg: CheckpointInfo,
        device: str | torch.device = "cpu",
        sources: tuple[str, str] = ("(in memory)", "(in memory)"),
    ):
        """`sources`: how errors name the two checkpoints (their folders when `load`ed)."""
        gk, dk = gcfg.kappa, dcfg.kappa
        if abs(gk - dk) > 1e-9:
            raise CheckpointError(
                f"generator and discriminator were trained with different kappa ({gk:g} vs {dk:g}): "
                "pass the discriminator trained on this generator"
            )
        self.generator, self.disc, self.device = generator.eval(), disc.eval(), torch.device(device)
        self.kappa = gcfg.kappa
        self.num_points = gcfg.num_points
        self.gripper = gcfg.gripper
        self.shared_encoder = _same_encoder(generator, disc)
        self.sources = sources
        self.max_points = MAX_POINTS_FACTOR * self.num_points
        head = getattr(generator, "head", None)  # once per reverse step (GraspGenerator.eps)
        if isinstance(head, torch.nn.Module) and not getattr(head, "_cancel_hook", False):
            head.register_forward_pre_hook(_cancel_hook)
            head._cancel_hook = True  # one hook however many predictors share the network
        # the networks as inference runs them (deploy.reverse): the per-cloud and per-step work
        # once; built from the weights now, so a predictor's weights are not changed afterwards
        self.reverse, self.scorer = ReverseLoop(self.generator), Scorer(self.disc)

    @classmethod
    def load(
        cls, generator_dir: str | Path, disc_dir: str | Path, device: str = "cpu"
    ) -> GraspPredictor:
        g, gcfg = load_generator(generator_dir, device)
        d, dcfg = load_discriminator(disc_dir, device)
        return cls(g, gcfg, d, dcfg, device, (str(generator_dir), str(disc_dir)))

    def gripper_description(self, gripper: str | None = None) -> GripperDescription:
        """The gripper to filter, refine and draw with: `gripper` (a name or description YAML),
        by default the one the checkpoints were trained for; refused when it is another."""
        from opengraspgen.grippers import GripperParams

        try:
            desc = GripperParams(gripper or self.gripper).load()
        except ValueError as e:
            raise ValueError(
                f"{e} (pass --gripper <the description YAML the models were trained with>)"
            ) from None
        if desc.name != self.gripper:
            raise ValueError(
                f"--gripper {gripper!r} is {desc.name!r}, but the checkpoints were trained for {self.gripper!r}"
            )
        return desc

    def downsample(self, points: np.ndarray, seed: int = 0) -> np.ndarray:
        """The cloud `predict(points, seed=seed)` works on: at most `max_points` of it."""
        return downsample(points, self.max_points, seed)

    def _finite(self, values: np.ndarray, what: str, which: int) -> None:
        """The last line of defence against broken weights (the loader refuses NaN ones): a
        NaN pose would be written as invalid JSON, or silently dropped by the cloud filter."""
        bad = ~np.isfinite(values.reshape(len(values), -1)).all(1)
        if bad.any():
            kind = ("generator", "discriminator")[which]
            raise CheckpointError(
                f"{kind} checkpoint {self.sources[which]}: {int(bad.sum())} of {len(values)} "
                f"{what} are NaN or infinite: its weights are broken (NaN / inf, or diverged); "
                "restore or retrain it"
            )

    @torch.no_grad()
    def predict(
        self,
        points: np.ndarray,
        n_samples: int = 200,
        top_k: int | None = None,
        threshold: float | None = None,
        remove_outliers: bool = True,
        seed: int = 0,
        cloud_filter: tuple[GripperDescription, CloudFilterParams] | None = None,
        refine: tuple[GripperDescription, RefineParams] | None = None,
        align: tuple[GripperDescription, AlignParams] | None = None,
        noise_scale: float = NOISE_SCALE,
        cancelled: Callable[[], bool] | None = None,
        scene: tuple[np.ndarray, GripperDescription, SceneParams] | None = None,
        timings: dict | None = None,
        guide_steps: int | None = None,
        sample_steps: int = SAMPLE_STEPS,
    ) -> Prediction:
        """Grasps for one cloud, best first. `align` = (the gripper, align params) turns the
        sampled grasps onto the (outlier-free) cloud's normals, then `refine` = (the gripper,
        refine params) corrects them against it, before they are scored; `cloud_filter` =
        (the gripper, filter params) then drops those the cloud shows colliding or empty.
        `noise_scale` in [0, 1] scales each reverse step's noise (`GraspGenerator.sample`).
        A cloud of more than `max_points` is first down-sampled (`downsample(points, seed)`).
        `cancelled`: polled between the reverse steps and the stages; Cancelled once true.
        `scene` = (the scene's cloud in the same frame, the gripper, scene params) drops, before
        ranking, the grasps whose open gripper or last stretch of approach hits the scene (the
        table, the neighbours: `deploy.scene`); the scene may include the object. `timings`, a
        dict, receives each phase's wall milliseconds (`Phases`: `make bench-infer`'s profile).
        `guide_steps`: at the last this many reverse steps (before the final one), grasps whose
        predicted end pose the scene check or the cloud filter would drop are re-drawn from
        those they keep (`guide`); default SCENE_GUIDE_STEPS with a scene, 0 without.
        `sample_steps`: at most this many reverse steps (0: all the trained T)."""
        with _cancellable(cancelled):
            return self._predict(
                points,
                n_samples,
                top_k,
                threshold,
                remove_outliers,
                seed,
                cloud_filter,
                refine,
                align,
                noise_scale,
                cancelled,
                scene,
                Phases(timings),
                guide_steps,
                sample_steps,
            )

    def predict_tries(
        self, points: np.ndarray, min_grasps: int, max_tries: int, seed: int = 0, **kw
    ) -> tuple[Prediction, int]:
        """`predict` again with seeds seed, seed + 1, ... until `min_grasps` grasps are kept or
        `max_tries` tries have run (GraspGen's loop; a scene drops most grasps of a generator
        that learnt objects floating free). (the union best first, top_k applied to it; the
        tries run)."""
        top_k = kw.pop("top_k", None)
        preds: list[Prediction] = []
        while not preds or (
            sum(len(q.scores) for q in preds) < min_grasps and len(preds) < max_tries
        ):
            preds.append(self.predict(points, seed=seed + len(preds), top_k=top_k, **kw))
        poses = np.concatenate([q.poses for q in preds])
        scores = np.concatenate([q.scores for q in preds])
        order = np.argsort(-scores, kind="stable")[:top_k]
        union = Prediction(
            poses[order],
            scores[order],
            preds[-1].points_used,
            sum(q.filtered_out for q in preds),
            sum(q.scene_dropped for q in preds),
        )
        return union, len(preds)

    def guide(
        self,
        steps: int,
        to_cloud: np.ndarray,
        points: np.ndarray,
        cloud_filter: tuple[GripperDescription, CloudFilterParams] | None,
        scene: tuple[np.ndarray, GripperDescription, SceneParams] | None,
    ) -> Callable[[int, torch.Tensor], torch.Tensor | None] | None:
        """The reverse loop's guide (`ReverseLoop.sample`): at the steps t = steps, ..., 1 it
        keeps the grasps whose predicted end pose passes the checks that follow the sampling,
        so the others are re-drawn from them: the scene check (`scene_keep`), and the cloud
        filter on `points` (the cloud in the frame the poses are mapped to) where any grasp
        passes both. None when steps is 0 or there is nothing to check."""
        if steps == 0 or (scene is None and cloud_filter is None):
            return None
        kappa, rotation = self.kappa, self.generator.cfg.rotation

        def keep(t: int, x0: torch.Tensor) -> torch.Tensor | None:
            if not 1 <= t <= steps:
                return None
            poses = from_cloud(to_cloud, state_to_poses(x0, kappa, rotation))
            free = np.ones(len(poses), dtype=bool)
            if scene is not None:
                near = crop_scene(scene[0], poses, scene[1], scene[2])
                free = scene_keep(near, poses, scene[1], scene[2])
            if cloud_filter is not None:
                both = free & filter_grasps(points, poses, *cloud_filter).keep
                free = both if both.any() else free
            return torch.from_numpy(free).to(x0.device)

        return keep

    def _predict(
        self,
        points: np.ndarray,
        n_samples: int,
        top_k: int | None,
        threshold: float | None,
        remove_outliers: bool,
        seed: int,
        cloud_filter: tuple[GripperDescription, CloudFilterParams] | None,
        refine: tuple[GripperDescription, RefineParams] | None,
        align: tuple[GripperDescription, AlignParams] | None,
        noise_scale: float,
        cancelled: Callable[[], bool] | None,
        scene: tuple[np.ndarray, GripperDescription, SceneParams] | None,
        clock: Phases,
        guide_steps: int | None,
        sample_steps: int,
    ) -> Prediction:
        _check(cancelled, "before the start")
        if guide_steps is None:
            guide_steps = 0 if scene is None else SCENE_GUIDE_STEPS
        steps = self.generator.reverse_steps(sample_steps)
        n_steps = steps or self.generator.num_steps
        if not 0 <= guide_steps < n_steps:
            raise ValueError(f"guide_steps must be in [0, {n_steps - 1}], got {guide_steps}")
        pts = check_points(np.asarray(points, dtype=np.float64), "input cloud")
        if scene is not None:  # checked before any work: the guide reads it while sampling
            scene = (check_points(scene[0], "scene cloud"), *scene[1:])
        pts = self.downsample(pts, seed).astype(np.float32)
        if remove_outliers:
            pts, _ = pc.remove_outliers(pts)
            if len(pts) < MIN_POINTS:
                raise InputError(
                    f"input cloud: only {len(pts)} points survive outlier removal (mean distance to "
                    "20 neighbours < 1.4 cm): the cloud is too sparse or in the wrong units"
                )
        rng = np.random.default_rng(seed)
        ex = cloud_example(pc.resample(pts, self.num_points, rng), self.kappa)
        cloud = torch.from_numpy(ex.points)[None].to(self.device)
        g = torch.Generator(device=self.device).manual_seed(seed)
        clock.mark("prepare")  # down-sampling, outlier removal, resampling, centring
        emb = self.generator.encoder(cloud)
        clock.mark("encoder")
        _check(cancelled, "after encoding the cloud")
        guide = self.guide(guide_steps, ex.to_cloud, pts, cloud_filter, scene)
        x = self.reverse.sample(
            self.generator.encode(cloud, emb), n_samples, g, noise_scale, clock.step, guide, steps
        )
        poses = from_cloud(ex.to_cloud, state_to_poses(x, self.kappa, self.generator.cfg.rotation))
        self._finite(poses, "sampled grasp poses", 0)
        clock.mark("reverse_loop")
        if align is not None:
            _check(cancelled, "before aligning")
            poses = align_grasps(pts, poses, align[0], align[1]).poses
        if refine is not None:
            _check(cancelled, "before refining")
            poses = refine_grasps(pts, poses, refine[0], refine[1]).poses
        clock.mark("align_refine")
        _check(cancelled, "before scoring")
        # the discriminator reads [kappa t, omega / pi] of the final poses, whatever the
        # generator's rotation encoding
        x = torch.from_numpy(poses_to_state(ex.to_cloud[None] @ poses, self.kappa)).to(self.device)
        ctx = self.disc.context(cloud, emb if self.shared_encoder else None)
        scores = torch.sigmoid(self.scorer.logits(ctx, x)).cpu().numpy()
        self._finite(scores, "scores", 1)
        clock.mark("scoring")
        keep = np.ones(len(poses), dtype=bool)
        if cloud_filter is not None:
            for s in range(0, len(poses), FILTER_CHUNK):  # per grasp: chunks change nothing
                _check(cancelled, "in the cloud filter")
                chunk = poses[s : s + FILTER_CHUNK]
                keep[s : s + FILTER_CHUNK] = filter_grasps(
                    pts, chunk, cloud_filter[0], cloud_filter[1]
                ).keep
        dropped = 0
        if scene is not None:
            _check(cancelled, "in the scene check")
            near = crop_scene(scene[0], poses, scene[1], scene[2])
            free = scene_keep(near, poses, scene[1], scene[2])
            dropped = int((keep & ~free).sum())
            keep &= free
        clock.mark("filters")  # the cloud filter and the scene check
        order = np.argsort(-scores, kind="stable")
        order = order[keep[order]]
        if threshold is not None:
            order = order[scores[order] >= threshold]
        if top_k is not None:
            order = order[:top_k]
        filtered = int((~keep).sum()) - dropped
        return Prediction(
            poses[order], scores[order].astype(np.float64), len(pts), filtered, dropped
        )
