"""The test objects resting on a table (the evaluation's `table/...` units, docs/design.md §14).

A robot sees its object standing on a table, not floating. Each test object is also evaluated
so:

1. **The pose**: the object stands on the table top (world z = 0) in its most probable stable
   pose (`trimesh.poses.compute_stable_poses`), centred over the origin (`stable_pose`).
2. **The clouds**, rendered with the table in view and segmented as a robot's perception would:
   - complete: the object's surface less the face it stands on (points within `CONTACT` of
     the table top), as a turntable scan of a standing object gives;
   - partial: the clouds' virtual depth camera, drawn as for the floating units, rays cast
     against the object *and* a `TABLE_HALF` square of table top; the table hides what lies
     under or behind it (a camera below the table sees only its underside and is drawn again);
     the hits on the object are the object's cloud, every hit is the scene's.
   The generator gets the object's cloud in the world frame (the table's), as a robot hands it
   over; its grasps come back in the mesh frame (the Example's transform), where they are
   simulated.
3. **The scene** (`TableUnit.scene`): what the camera saw of the table and the object (the full
   `TABLE_STEP` grid of the table top with the depth noise for a complete unit), for the
   scene filter of `infer --scene` (`deploy.scene`), in the mesh frame.
4. **The simulation with the table** (`table_collisions`): a grasp whose open gripper, or the
   volume it sweeps over its last `deploy.scene` approach (5 cm), reaches below the table top
   fails as an initial collision, whatever the shake would say. Every other grasp is simulated
   as the floating ones are, by the same `resimulate` stage: the fingers close within the open
   gripper's boxes (a convex set above the table stays above it) and the robot lifts the object
   off the table before it shakes. The test is exact for the gripper's collision boxes (the
   default gripper's own geoms) against the table's half-space: a box is above it when all its
   corners are.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import trimesh

from opengraspgen.deploy.scene import DEFAULT as SCENE_DEFAULT
from opengraspgen.deploy.scene import box_corners, swept_boxes
from opengraspgen.grippers import GripperDescription
from opengraspgen.io import derive_seed
from opengraspgen.learning.views import COMPLETE_OVERSAMPLE, Example
from opengraspgen.pointcloud import (
    CloudParams,
    NotVisibleError,
    centre,
    complete_cloud,
    partial_cloud,
    resample,
)

CONTACT = 0.003  # m: the object's surface this near the table top is the face it stands on
TABLE_HALF = 0.3  # m: half the side of the square table top around the object
TABLE_STEP = 0.005  # m: the complete unit's table grid (the partial unit's is the camera's)
CAMERA_TRIES = 10  # cameras drawn until one sees min_visible_points of the object


def stable_pose(mesh: trimesh.Trimesh) -> np.ndarray:
    """4x4 mesh frame -> world: the mesh in its most probable stable pose, standing on z = 0,
    its bounding box centred over the origin."""
    transforms, probs = trimesh.poses.compute_stable_poses(mesh)
    T = np.asarray(transforms[int(np.argmax(probs))], dtype=np.float64)
    placed = mesh.copy()
    placed.apply_transform(T)
    lo, hi = placed.bounds
    shift = np.eye(4)
    shift[:3, 3] = [-(lo[0] + hi[0]) / 2, -(lo[1] + hi[1]) / 2, -lo[2]]
    return shift @ T


def table_top(half: float = TABLE_HALF) -> trimesh.Trimesh:
    """The table top: a `half`-sized square at z = 0 (two triangles; rays hit it from either side)."""
    v = np.array([[-half, -half, 0], [half, -half, 0], [half, half, 0], [-half, half, 0]], float)
    return trimesh.Trimesh(v, [[0, 1, 2], [0, 2, 3]], process=False)


def table_grid(rng: np.random.Generator, noise: float, half: float = TABLE_HALF) -> np.ndarray:
    """(N, 3) the table top as a depth camera above it sees it: a TABLE_STEP grid, noise along z."""
    g = np.arange(-half, half + 1e-9, TABLE_STEP)
    x, y = np.meshgrid(g, g)
    return np.c_[x.ravel(), y.ravel(), rng.normal(0.0, noise, x.size)]


def _on_object(points: np.ndarray) -> np.ndarray:
    return points[:, 2] > CONTACT


def _partial_on_table(placed: trimesh.Trimesh, clouds: CloudParams, rng: np.random.Generator):
    """(object points, every point seen) of the first camera that sees enough of the object."""
    world = trimesh.util.concatenate([placed, table_top()])
    for _ in range(CAMERA_TRIES):
        try:
            seen = partial_cloud(world, clouds, rng).points.astype(np.float64)
        except NotVisibleError:
            continue
        obj = seen[_on_object(seen)]
        if len(obj) >= clouds.min_visible_points:
            return obj, seen
    raise NotVisibleError(f"{CAMERA_TRIES} cameras tried, none saw the object above the table")


@dataclass(frozen=True)
class TableUnit:
    """One (object on the table, cloud kind): the generator's input and the scene, mesh frame."""

    ex: Example  # the object's cloud; to_cloud maps the mesh frame to its (world, centred) frame
    scene: np.ndarray  # (M, 3) float64: the table and object points seen, mesh frame
    pose: np.ndarray  # 4x4 mesh frame -> world (the table top is world z = 0)


def table_unit(mesh, kind: str, clouds: CloudParams, kappa: float, seed: int) -> TableUnit:
    """The table unit of one object and cloud kind, seeded (NotVisibleError: no camera saw it)."""
    rng = np.random.default_rng(seed)
    T = stable_pose(mesh)
    placed = mesh.copy()
    placed.apply_transform(T)
    if kind == "complete":
        pts = complete_cloud(placed, COMPLETE_OVERSAMPLE * clouds.num_points, rng)
        obj = pts[_on_object(pts)].astype(np.float64)
        scene = np.concatenate([obj, table_grid(rng, clouds.depth_noise)])
    else:
        obj, scene = _partial_on_table(placed, clouds, rng)
    pts, shift = centre(resample(obj.astype(np.float32), clouds.num_points, rng))
    ex = Example((pts * kappa).astype(np.float32), shift @ T, None)
    to_mesh = np.linalg.inv(T)
    return TableUnit(ex, scene @ to_mesh[:3, :3].T + to_mesh[:3, 3], T)


def table_cloud(mesh, kind: str, clouds: CloudParams, kappa: float, seed: int) -> Example:
    """The generator's input of a table unit (`sample_on_generator.sample_object`'s `cloud`)."""
    return table_unit(mesh, kind, clouds, kappa, seed).ex


def unit_table(o, kind: str, clouds: CloudParams, kappa: float, seed: int) -> TableUnit:
    """The table unit the generator sampled from for object o, rebuilt from the evaluation seed
    (the seed `sample_object` derives, as `evaluation.clouds.unit_cloud` does)."""
    return table_unit(
        o.mesh, kind, clouds, kappa, derive_seed(derive_seed(seed, o.id), "cloud", kind)
    )


def lowest_reach(
    poses: np.ndarray, pose: np.ndarray, gripper: GripperDescription, approach: float
) -> np.ndarray:
    """(G,) the lowest world z (m) that the open gripper's boxes of each grasp (G, 4, 4, mesh
    frame), stretched back over its last `approach` m, reach with the object placed by `pose`."""
    poses = np.asarray(poses, dtype=np.float64).reshape(-1, 4, 4)
    if not len(poses):
        return np.zeros(0)
    corners = box_corners(swept_boxes(gripper, approach))
    world = np.asarray(pose, dtype=np.float64)[None] @ poses
    return (np.einsum("gj,cj->gc", world[:, 2, :3], corners) + world[:, 2, 3][:, None]).min(1)


def table_collisions(
    poses: np.ndarray, pose: np.ndarray, gripper: GripperDescription, approach: float | None = None
) -> np.ndarray:
    """(G,) bool: the grasps (G, 4, 4, mesh frame) whose open gripper or last `approach` m of
    approach reach below the table top of the object placed by `pose` (mesh -> world)."""
    approach = SCENE_DEFAULT.approach if approach is None else approach
    return lowest_reach(poses, pose, gripper, approach) < 0.0
