"""Views of an object as the networks see them, and the example builder shared by training,
sampling, evaluation and inference.

A `View` is one source of points for an object: the complete surface (a dense sample) or one
partial single-view render (docs/design.md §11). Rendering is the slow part (ray casting), so training
renders a few views per object once (`build_views`) and draws fresh examples from them every step
(`make_example`: resample the points, add outliers, rotate cloud and grasps together about the
cloud mean, centre, scale by kappa). Every draw takes an explicit `np.random.Generator`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import trimesh

from opengraspgen import pointcloud as pc
from opengraspgen.io import derive_seed
from opengraspgen.model.state import Rotation, poses_to_state

# A complete view keeps this many times num_points surface samples to resample from.
COMPLETE_OVERSAMPLE = 4


@dataclass
class View:
    points: np.ndarray  # (M, 3) float32, mesh frame
    partial: pc.PartialView | None  # the camera's view for a partial cloud, None for complete

    @property
    def is_partial(self) -> bool:
        return self.partial is not None


def complete_view(mesh: trimesh.Trimesh, params: pc.CloudParams, rng: np.random.Generator) -> View:
    return View(pc.complete_cloud(mesh, COMPLETE_OVERSAMPLE * params.num_points, rng), None)


def partial_view(mesh: trimesh.Trimesh, params: pc.CloudParams, rng: np.random.Generator) -> View:
    v = pc.partial_cloud_retry(mesh, params, rng)
    return View(v.points, v)


def build_views(
    mesh: trimesh.Trimesh, params: pc.CloudParams, n_partial: int, seed: int
) -> list[View]:
    """[complete, partial_1 .. partial_n]; a partial view that sees too little is skipped."""
    views = [complete_view(mesh, params, np.random.default_rng(derive_seed(seed, "complete")))]
    for i in range(n_partial):
        try:
            views.append(
                partial_view(mesh, params, np.random.default_rng(derive_seed(seed, "partial", i)))
            )
        except pc.NotVisibleError:
            continue
    return views


def tcp_positions(poses: np.ndarray, depth: float) -> np.ndarray:
    """(G, 3) TCP points: the base frame shifted by `depth` along its approach axis (+z)."""
    return poses[:, :3, 3] + depth * poses[:, :3, 2]


def visible(view: View, poses: np.ndarray, depth: float, radius: float) -> np.ndarray:
    """(G,) bool: grasps usable as positives for this view (all of them for a complete view)."""
    if not view.is_partial:
        return np.ones(len(poses), dtype=bool)
    return pc.visible_positive_mask(tcp_positions(poses, depth), view.points, radius)


@dataclass
class Example:
    points: np.ndarray  # (N, 3) float32: cloud frame times kappa (the network input)
    to_cloud: np.ndarray  # 4x4 mesh frame -> cloud frame (rotation augmentation, then centring)
    states: np.ndarray | None  # (G, 6 or 9) float32 states of the given poses, or None


def make_example(
    view: View,
    params: pc.CloudParams,
    kappa: float,
    rng: np.random.Generator,
    poses: np.ndarray | None = None,
    augment: bool = True,
    rotation: Rotation = "axis_angle",
) -> Example:
    """One network input from a view: resample to num_points; with `augment`, outliers and a
    uniform random rotation about the cloud mean; then centre and scale by kappa. Poses (G,4,4)
    in the mesh frame, if given, go through the same transform and come back as states (with
    the generator's `rotation` encoding)."""
    pts = pc.resample(view.points, params.num_points, rng)
    T = np.eye(4)
    if augment:
        if view.is_partial:
            pts = pc.add_silhouette_outliers(
                pts, view.partial, params.outlier_fraction, params.outlier_max_offset, rng
            )
        else:
            pts = pc.add_offset_outliers(
                pts, params.outlier_fraction, params.outlier_max_offset, rng
            )
        pts, _, T = pc.random_rotation_about_mean(pts, np.zeros((0, 4, 4)), rng)
    pts, shift = pc.centre(pts)
    to_cloud = shift @ T
    states = None if poses is None else poses_to_state(to_cloud[None] @ poses, kappa, rotation)
    return Example((pts * kappa).astype(np.float32), to_cloud, states)


def validation_example(
    mesh: trimesh.Trimesh, object_id: str, params: pc.CloudParams, kappa: float, seed: int
) -> Example:
    """The fixed, unaugmented complete-cloud input of a validation object."""
    view = build_views(mesh, params, 0, derive_seed(seed, "val-view", object_id))[0]
    return make_example(
        view,
        params,
        kappa,
        np.random.default_rng(derive_seed(seed, "val", object_id)),
        augment=False,
    )


def cloud_example(points: np.ndarray, kappa: float) -> Example:
    """Inference input from an observed cloud (N, 3) in its own frame: centre and scale only."""
    pts, shift = pc.centre(np.asarray(points, dtype=np.float32))
    return Example((pts * kappa).astype(np.float32), shift, None)


def from_cloud(to_cloud: np.ndarray, poses_cloud: np.ndarray) -> np.ndarray:
    """Poses in the cloud frame (G, 4, 4) -> the original (mesh / input) frame."""
    inv = np.linalg.inv(to_cloud)
    return inv[None] @ poses_cloud
