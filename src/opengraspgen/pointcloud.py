"""Object point clouds for training and inference (docs/design.md §11, §15), in NumPy.

The networks see a point cloud of the object, never its mesh. Training shows them two kinds:
complete clouds (area-weighted samples of the whole surface) and partial single-view clouds, what
a depth camera sees of the object from one side. A partial view is rendered by casting one pinhole
ray per pixel of a virtual `image_size` x `image_size` depth image (embree via trimesh) from a
camera at a random direction and distance around the object, then adding Gaussian depth noise
along each ray. Only grasps near what the camera saw stay positives for that view
(`visible_positive_mask`).

Augmentation models the two errors of real segmented depth clouds:
- silhouette outliers ("flying pixels", `add_silhouette_outliers`, partial clouds): a depth
  camera blends foreground and background depth in the pixels just outside the object's
  silhouette, and a segmentation mask that bleeds over the edge keeps them. They are placed on
  the rays of the background pixels bordering the silhouette, behind the edge's depth. These rays
  miss the object, so the outliers are in free space; rays of the object's own edge pixels
  would run into the solid behind the hit.
- offset outliers (`add_offset_outliers`, complete clouds, which have no camera): points pushed
  off the surface, outward along the face normal's hemisphere, by 5 mm to `outlier_max_offset`.

Frames: everything here is in the object mesh frame, metres. The random rotation
(`random_rotation_about_mean`) moves points and grasps together; `centre` puts the cloud on its
own mean (the networks' frame) and returns the shift so grasps can move there and back:
    centred, T = centre(points); poses_c = T @ poses; poses = invert_pose(T) @ poses_c.
At inference, `remove_outliers` is GraspGen's k-NN filter (mean distance to the k nearest
neighbours, L1 metric as in GraspGen's code).

Every random draw comes from the `np.random.Generator` passed in, in a fixed order, so a seed
fixes the result.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import trimesh
from scipy.spatial import cKDTree

from opengraspgen.se3 import make_pose, random_rotations, rotation_from_z, transform_points

# Smallest outward offset of an `add_offset_outliers` point (m): closer than this it would be
# indistinguishable from depth noise and not an outlier.
MIN_OFFSET = 0.005


@dataclass(frozen=True)
class CloudParams:
    """`clouds:` section of params.yaml (docs/design.md §11).

    Defaults (`DEFAULT_CLOUD_PARAMS`): num_points 2048, partial_fraction 0.5, camera_distance
    (0.3, 0.6) m, fov_deg 60, image_size 256 (the design's value: 10-20 ms per view for a
    5000-face object on 2 CPU cores with embree, ~35 ms when it fills the image; lower it for
    speed at the cost of fewer seen points), depth_noise 0.0015 m, outlier_fraction 0.02,
    outlier_max_offset 0.05 m, visible_radius 0.03 m, min_visible_points 64.

    At 256 px a 5-20 cm object gets a few hundred to a few thousand hits, often fewer than
    num_points, so `resample` repeats points. The caller picks partial clouds with
    rng.random() < partial_fraction.
    """

    num_points: int  # points per cloud given to the networks
    partial_fraction: float  # share of partial single-view clouds in training
    camera_distance: tuple[float, float]  # m, min/max camera distance from the bbox centre
    fov_deg: float  # degrees, full field of view of the square pinhole camera
    image_size: int  # pixels per side of the virtual depth image (one ray each)
    depth_noise: float  # m, std of the Gaussian depth noise along each ray
    outlier_fraction: float  # share of a cloud's points replaced by outliers (augmentation)
    outlier_max_offset: float  # m, farthest an outlier lies behind the edge / off the surface
    visible_radius: float  # m, a view keeps a positive if its TCP is this close to a seen point
    min_visible_points: int  # fewer ray hits than this is an error (retry another camera)

    def validate(self) -> None:
        if self.num_points < 1:
            raise ValueError(f"num_points must be >= 1, got {self.num_points}")
        if not 0 <= self.partial_fraction <= 1:
            raise ValueError(f"partial_fraction must be in [0, 1], got {self.partial_fraction}")
        if len(self.camera_distance) != 2:
            raise ValueError(f"camera_distance must be [min, max] in m, got {self.camera_distance}")
        lo, hi = self.camera_distance
        if not 0 < lo <= hi:
            raise ValueError(
                f"camera_distance must satisfy 0 < min <= max (m), got {self.camera_distance}"
            )
        if not 0 < self.fov_deg < 180:
            raise ValueError(f"fov_deg must be in (0, 180) degrees, got {self.fov_deg}")
        if self.image_size < 8:
            raise ValueError(f"image_size must be >= 8 pixels, got {self.image_size}")
        if self.depth_noise < 0:
            raise ValueError(f"depth_noise must be >= 0 m, got {self.depth_noise}")
        if not 0 <= self.outlier_fraction <= 0.5:
            raise ValueError(f"outlier_fraction must be in [0, 0.5], got {self.outlier_fraction}")
        if self.outlier_max_offset < MIN_OFFSET:
            raise ValueError(
                f"outlier_max_offset must be >= {MIN_OFFSET} m (the smallest offset of an "
                f"offset outlier), got {self.outlier_max_offset}"
            )
        if self.visible_radius <= 0:
            raise ValueError(f"visible_radius must be > 0 m, got {self.visible_radius}")
        if not 1 <= self.min_visible_points <= self.image_size**2:
            raise ValueError(
                f"min_visible_points must be in [1, image_size^2 = {self.image_size**2}], "
                f"got {self.min_visible_points}"
            )


DEFAULT_CLOUD_PARAMS = CloudParams(
    num_points=2048,
    partial_fraction=0.5,
    camera_distance=(0.3, 0.6),
    fov_deg=60.0,
    image_size=256,
    depth_noise=0.0015,
    outlier_fraction=0.02,
    outlier_max_offset=0.05,
    visible_radius=0.03,
    min_visible_points=64,
)


class NotVisibleError(ValueError):
    """A partial view saw too few points of the object (too small, too far, or out of view)."""


# --- complete clouds -------------------------------------------------------------------------


def _sample_surface(
    mesh: trimesh.Trimesh, n: int, rng: np.random.Generator
) -> tuple[np.ndarray, np.ndarray]:
    """n area-weighted surface points (float64) and the index of the face each lies on."""
    areas = np.asarray(mesh.area_faces, dtype=np.float64)
    total = areas.sum()
    if not total > 0:
        raise ValueError("mesh has no surface area: cannot sample a point cloud from it")
    cdf = np.cumsum(areas) / total
    face = np.minimum(np.searchsorted(cdf, rng.random(n), side="right"), len(areas) - 1)
    uv = rng.random((n, 2))
    flip = uv.sum(1) > 1  # fold the unit square onto the triangle: uniform in the triangle
    uv[flip] = 1 - uv[flip]
    tri = np.asarray(mesh.triangles, dtype=np.float64)[face]
    pts = tri[:, 0] + uv[:, :1] * (tri[:, 1] - tri[:, 0]) + uv[:, 1:] * (tri[:, 2] - tri[:, 0])
    return pts, face


def complete_cloud(mesh: trimesh.Trimesh, n: int, rng: np.random.Generator) -> np.ndarray:
    """(n, 3) float32 points uniform on the mesh surface (area-weighted), mesh frame."""
    return _sample_surface(mesh, n, rng)[0].astype(np.float32)


# --- partial single-view clouds --------------------------------------------------------------


@dataclass
class PartialView:
    """What one virtual depth camera saw of the object; all in the mesh frame, metres."""

    points: np.ndarray  # (M, 3) float32 ray hits with depth noise, in pixel order
    camera_position: np.ndarray  # (3,) camera centre
    edge_rays: np.ndarray  # (E, 3) unit directions of background pixels bordering the silhouette
    edge_depths: np.ndarray  # (E,) noiseless hit distance of the nearest adjacent object pixel


def camera_rays(params: CloudParams, forward: np.ndarray, roll: float) -> np.ndarray:
    """(S*S, 3) unit pinhole ray directions, row-major pixels, for a camera looking along
    `forward` rolled by `roll` rad about it (image x right, y down, z forward)."""
    S = params.image_size
    R = rotation_from_z(forward)
    c, s = np.cos(roll), np.sin(roll)
    right = c * R[:, 0] + s * R[:, 1]
    down = np.cross(R[:, 2], right)
    f_px = (S / 2) / np.tan(np.radians(params.fov_deg) / 2)
    uv = (np.arange(S) + 0.5 - S / 2) / f_px
    v, u = np.meshgrid(uv, uv, indexing="ij")  # v: rows (down), u: columns (right)
    d = u.reshape(-1, 1) * right + v.reshape(-1, 1) * down + R[:, 2]
    return d / np.linalg.norm(d, axis=1, keepdims=True)


def _silhouette_edges(depth: np.ndarray) -> np.ndarray:
    """Per pixel of an (S, S) depth image (inf = background): the smallest depth among its
    4-neighbours if it is a background pixel bordering the object, else inf."""
    pad = np.pad(depth, 1, constant_values=np.inf)
    nb = np.minimum.reduce([pad[:-2, 1:-1], pad[2:, 1:-1], pad[1:-1, :-2], pad[1:-1, 2:]])
    return np.where(np.isinf(depth), nb, np.inf)


def partial_cloud(
    mesh: trimesh.Trimesh, params: CloudParams, rng: np.random.Generator
) -> PartialView:
    """One single-view depth cloud of the mesh from a random camera.

    The camera sits at a direction uniform on the sphere and a distance uniform in
    `camera_distance` from the mesh's bounding-box centre, looks at that centre and is rolled
    uniformly about its axis. Raises NotVisibleError (a ValueError) when fewer than
    `min_visible_points` rays hit the mesh."""
    target = np.asarray(mesh.bounds, dtype=np.float64).mean(0)
    direction = rng.normal(size=3)
    direction /= np.linalg.norm(direction)
    distance = rng.uniform(*params.camera_distance)
    roll = rng.uniform(0, 2 * np.pi)
    cam = target + distance * direction
    rays = camera_rays(params, -direction, roll)
    origins = np.broadcast_to(cam, rays.shape)
    loc, ray_idx, _ = mesh.ray.intersects_location(origins, rays, multiple_hits=False)
    order = np.argsort(ray_idx, kind="stable")  # pixel order, whatever the backend returns
    loc, ray_idx = loc[order], ray_idx[order]
    if len(ray_idx) < params.min_visible_points:
        raise NotVisibleError(
            f"partial view saw {len(ray_idx)} points, fewer than min_visible_points="
            f"{params.min_visible_points} (camera {distance:.3f} m from the object centre, "
            f"object extents {np.round(mesh.extents, 4).tolist()} m): object too small, too "
            f"far or out of the {params.fov_deg} deg view"
        )
    hit_depth = np.linalg.norm(loc - cam, axis=1)
    noisy = hit_depth + rng.normal(0.0, params.depth_noise, size=len(hit_depth))
    points = cam + noisy[:, None] * rays[ray_idx]
    depth = np.full(len(rays), np.inf)
    depth[ray_idx] = hit_depth
    edge = _silhouette_edges(depth.reshape(params.image_size, params.image_size)).ravel()
    edge_idx = np.flatnonzero(np.isfinite(edge))
    return PartialView(
        points=points.astype(np.float32),
        camera_position=cam,
        edge_rays=rays[edge_idx],
        edge_depths=edge[edge_idx],
    )


def partial_cloud_retry(
    mesh: trimesh.Trimesh, params: CloudParams, rng: np.random.Generator, tries: int = 5
) -> PartialView:
    """`partial_cloud`, drawing a new camera up to `tries` times while too little is seen."""
    for attempt in range(tries):
        try:
            return partial_cloud(mesh, params, rng)
        except NotVisibleError as err:
            if attempt == tries - 1:
                raise NotVisibleError(f"{tries} cameras tried, none saw enough: {err}") from err
    raise ValueError(f"tries must be >= 1, got {tries}")


# --- resampling and outliers -----------------------------------------------------------------


def resample(points: np.ndarray, n: int, rng: np.random.Generator) -> np.ndarray:
    """n of the points in random order: without replacement when there are at least n, else
    every point once plus random repeats."""
    m = len(points)
    if m == 0:
        raise ValueError("cannot resample an empty point cloud")
    if m >= n:
        idx = rng.choice(m, size=n, replace=False)
    else:
        idx = rng.permutation(np.concatenate([np.arange(m), rng.integers(0, m, size=n - m)]))
    return points[idx]


def _outlier_slots(n: int, fraction: float, rng: np.random.Generator) -> np.ndarray:
    k = round(fraction * n)
    return rng.choice(n, size=k, replace=False)


def add_silhouette_outliers(
    points: np.ndarray,
    view: PartialView,
    fraction: float,
    max_offset: float,
    rng: np.random.Generator,
) -> np.ndarray:
    """For partial clouds: a copy of `points` with round(fraction * n) random ones replaced by
    flying pixels, each on a random silhouette-bordering background ray of `view` at depth
    edge_depth + U(0, max_offset), i.e. just outside the silhouette and behind the edge.
    Unchanged when the view has no silhouette (the object filled the image)."""
    out = points.copy()
    if len(view.edge_rays) == 0:
        return out
    slots = _outlier_slots(len(points), fraction, rng)
    edge = rng.integers(0, len(view.edge_rays), size=len(slots))
    depth = view.edge_depths[edge] + rng.uniform(0.0, max_offset, size=len(slots))
    out[slots] = view.camera_position + depth[:, None] * view.edge_rays[edge]
    return out


def add_offset_outliers(
    points: np.ndarray,
    fraction: float,
    max_offset: float,
    rng: np.random.Generator,
    normals: np.ndarray | None = None,
) -> np.ndarray:
    """For complete clouds (no camera): a copy of `points` with round(fraction * n) random ones
    moved by U(MIN_OFFSET, max_offset) along a random unit direction, flipped into the outward
    hemisphere of the point's surface normal when `normals` (n, 3) is given."""
    out = points.copy()
    slots = _outlier_slots(len(points), fraction, rng)
    d = rng.normal(size=(len(slots), 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    if normals is not None:
        nrm = np.asarray(normals, dtype=np.float64)[slots]
        d *= np.where(np.sum(d * nrm, axis=1, keepdims=True) < 0, -1.0, 1.0)
    r = rng.uniform(MIN_OFFSET, max_offset, size=len(slots))
    out[slots] = points[slots] + r[:, None] * d
    return out


# --- frames ----------------------------------------------------------------------------------


def random_rotation_about_mean(
    points: np.ndarray, poses: np.ndarray, rng: np.random.Generator
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Rotate the cloud (N, 3) and grasps (G, 4, 4) together by one Haar-uniform rotation about
    the cloud's mean. Returns (points_rot, poses_rot, T) with poses_rot = T @ poses and
    points_rot = T applied to points (same dtype as `points`)."""
    R = random_rotations(1, rng)[0]
    mu = np.asarray(points, dtype=np.float64).mean(0)
    T = make_pose(R, mu - R @ mu)
    pts = transform_points(T, np.asarray(points, dtype=np.float64)).astype(points.dtype)
    return pts, T @ np.asarray(poses, dtype=np.float64), T


def centre(points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(points - mean, T_shift): T_shift is the 4x4 translation from the original frame to the
    centred one. Grasps go there with T_shift @ pose and back with invert_pose(T_shift) @ pose."""
    mu = np.asarray(points, dtype=np.float64).mean(0)
    centred = (np.asarray(points, dtype=np.float64) - mu).astype(points.dtype)
    return centred, make_pose(np.eye(3), -mu)


# --- visibility and inference-time filtering -------------------------------------------------


def visible_positive_mask(
    tcp_positions: np.ndarray, visible_points: np.ndarray, radius: float
) -> np.ndarray:
    """(G,) bool: True where a TCP lies within `radius` (m, Euclidean) of a visible point."""
    tcp = np.asarray(tcp_positions, dtype=np.float64).reshape(-1, 3)
    vis = np.asarray(visible_points, dtype=np.float64).reshape(-1, 3)
    if len(tcp) == 0 or len(vis) == 0:
        return np.zeros(len(tcp), dtype=bool)
    d, _ = cKDTree(vis).query(tcp, k=1, distance_upper_bound=radius)
    return d <= radius


def remove_outliers(
    points: np.ndarray, k: int = 20, threshold: float = 0.014, p: float = 1.0
) -> tuple[np.ndarray, np.ndarray]:
    """GraspGen's inference filter: drop points whose mean distance to their k nearest other
    points is >= threshold (m). p is the Minkowski metric: 1 (L1, GraspGen's `norm=1`) by
    default. With n <= k points, the n - 1 others are the neighbours; a single point is kept.
    Returns (kept_points, kept_mask)."""
    pts = np.asarray(points)
    n = len(pts)
    k_eff = min(k, n - 1)
    if k_eff < 1:
        return pts.copy(), np.ones(n, dtype=bool)
    d, _ = cKDTree(np.asarray(pts, dtype=np.float64)).query(pts, k=k_eff + 1, p=p)
    # column 0 is the point itself (distance 0; a duplicate point is an equally good stand-in)
    mask = d[:, 1:].mean(1) < threshold
    return pts[mask], mask
