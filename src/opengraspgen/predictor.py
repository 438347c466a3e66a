"""Grasps for one observed point cloud: the Python API behind `bench-infer` (and the inference CLI).

    predictor = GraspPredictor.load("data/train_generator", "data/train_discriminator/on_generator")
    result = predictor.predict(points)        # points (N, 3) in metres, any frame
    result.poses, result.scores               # best first, poses in the input frame

The discriminator reuses the generator's frozen encoder (docs/design.md §13), so the cloud is encoded once
and both networks share the embedding; scoring G grasps is then an MLP over G rows (memory grows
with G only). Steps: optional outlier removal (docs/design.md §15), resample to the model's point count,
centre and scale by kappa, sample (the reverse steps' noise scaled by `noise_scale`, default
`NOISE_SCALE`), map back to the input frame, optionally turn each grasp about
its approach until its jaws close along the cloud's normals (`align`, opengraspgen.align),
optionally correct each grasp against the cloud (`refine`, opengraspgen.refine: centred between
the pads, backed off until the open gripper clears the cloud), score, optionally drop the grasps the observed cloud shows
colliding or empty (`cloud_filter`, opengraspgen.cloud_filter), sort.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from opengraspgen import pointcloud as pc
from opengraspgen.align import AlignParams, align_grasps
from opengraspgen.cloud_filter import CloudFilterParams, filter_grasps
from opengraspgen.cloud_io import MIN_POINTS, InputError, check_points
from opengraspgen.grippers.description import GripperDescription
from opengraspgen.model.checkpoint import (
    CheckpointError,
    CheckpointInfo,
    load_discriminator,
    load_generator,
)
from opengraspgen.model.discriminator import GraspDiscriminator
from opengraspgen.model.generator import GraspGenerator
from opengraspgen.model.state import poses_to_state, state_to_poses
from opengraspgen.refine import RefineParams, refine_grasps
from opengraspgen.views import cloud_example, from_cloud

# The reverse steps' noise scale of inference unless told otherwise: the evaluate stage's
# `noise_scale` in params.yaml (a test holds them equal). 0.5 was chosen on the training objects
# (`make bench-sampling-noise`, docs/learning.md Lever 7); 1 is the DDPM sampler as trained.
NOISE_SCALE = 0.5


@dataclass
class Prediction:
    poses: np.ndarray  # (K, 4, 4) input frame, best first
    scores: np.ndarray  # (K,) discriminator success probabilities in [0, 1], descending
    points_used: int  # points left after outlier removal
    filtered_out: int = 0  # grasps the cloud filter dropped (before top_k / threshold)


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
    ):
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

    @classmethod
    def load(
        cls, generator_dir: str | Path, disc_dir: str | Path, device: str = "cpu"
    ) -> GraspPredictor:
        g, gcfg = load_generator(generator_dir, device)
        d, dcfg = load_discriminator(disc_dir, device)
        return cls(g, gcfg, d, dcfg, device)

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
    ) -> Prediction:
        """Grasps for one cloud, best first. `align` = (the gripper, align params) turns the
        sampled grasps onto the (outlier-free) cloud's normals, then `refine` = (the gripper,
        refine params) corrects them against it, before they are scored; `cloud_filter` =
        (the gripper, filter params) then drops those the cloud shows colliding or empty.
        `noise_scale` in [0, 1] scales each reverse step's noise (`GraspGenerator.sample`)."""
        pts = check_points(np.asarray(points, dtype=np.float64), "input cloud").astype(np.float32)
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
        emb = self.generator.encoder(cloud)
        index = torch.zeros(n_samples, dtype=torch.long, device=self.device)
        x = self.generator.sample(self.generator.obj_proj(emb), index, g, noise_scale)
        poses = from_cloud(ex.to_cloud, state_to_poses(x, self.kappa, self.generator.cfg.rotation))
        if align is not None:
            poses = align_grasps(pts, poses, align[0], align[1]).poses
        if refine is not None:
            poses = refine_grasps(pts, poses, refine[0], refine[1]).poses
        # the discriminator reads [kappa t, omega / pi] of the final poses, whatever the
        # generator's rotation encoding
        x = torch.from_numpy(poses_to_state(ex.to_cloud[None] @ poses, self.kappa)).to(self.device)
        demb = emb if self.shared_encoder else self.disc.embed(cloud)
        scores = torch.sigmoid(self.disc.logits(demb, index, x)).cpu().numpy()
        keep = np.ones(len(poses), dtype=bool)
        if cloud_filter is not None:
            keep = filter_grasps(pts, poses, cloud_filter[0], cloud_filter[1]).keep
        order = np.argsort(-scores, kind="stable")
        order = order[keep[order]]
        if threshold is not None:
            order = order[scores[order] >= threshold]
        if top_k is not None:
            order = order[:top_k]
        return Prediction(
            poses[order], scores[order].astype(np.float64), len(pts), int((~keep).sum())
        )
