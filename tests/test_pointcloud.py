from dataclasses import replace

import numpy as np
import pytest
import trimesh
from scipy.spatial import cKDTree

from opengraspgen.config import from_dict, to_dict
from opengraspgen.learning.views import COMPLETE_OVERSAMPLE, build_views, from_cloud, make_example
from opengraspgen.model.state import state_to_poses
from opengraspgen.pointcloud import (
    DEFAULT_CLOUD_PARAMS,
    MIN_OFFSET,
    CloudParams,
    NotVisibleError,
    add_offset_outliers,
    add_silhouette_outliers,
    centre,
    complete_cloud,
    partial_cloud,
    partial_cloud_retry,
    random_rotation_about_mean,
    remove_outliers,
    resample,
    visible_positive_mask,
)
from opengraspgen.se3 import invert_pose, make_pose, random_rotations

P = DEFAULT_CLOUD_PARAMS
BOX = (0.10, 0.06, 0.04)


def rng(seed: int = 0) -> np.random.Generator:
    return np.random.default_rng(seed)


def box_surface_distance(p: np.ndarray, extents) -> np.ndarray:
    """Unsigned distance of points to the surface of an origin-centred box."""
    h = np.asarray(extents) / 2
    q = np.abs(p) - h
    outside = np.linalg.norm(np.maximum(q, 0), axis=1)
    inside = -np.minimum(q.max(1), 0)
    return np.where(q.max(1) > 0, outside, inside)


def box_normals(p: np.ndarray, extents) -> np.ndarray:
    h = np.asarray(extents) / 2
    axis = np.argmax(np.abs(p) / h, axis=1)
    n = np.zeros_like(p, dtype=np.float64)
    n[np.arange(len(p)), axis] = np.sign(p[np.arange(len(p)), axis])
    return n


def recast_depth(mesh, cam, points):
    """True hit distance along the rays from cam through points (inf on a miss)."""
    d = points.astype(np.float64) - cam
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    loc, idx, _ = mesh.ray.intersects_location(
        np.broadcast_to(cam, d.shape), d, multiple_hits=False
    )
    out = np.full(len(points), np.inf)
    out[idx] = np.linalg.norm(loc - cam, axis=1)
    return out


# --- params --------------------------------------------------------------------------------


def test_default_params_valid():
    P.validate()


@pytest.mark.parametrize(
    "change, word",
    [
        ({"num_points": 0}, "num_points"),
        ({"partial_fraction": 1.5}, "partial_fraction"),
        ({"camera_distance": (0.6, 0.3)}, "camera_distance"),
        ({"camera_distance": (0.0, 0.3)}, "camera_distance"),
        ({"fov_deg": 180.0}, "fov_deg"),
        ({"image_size": 4}, "image_size"),
        ({"depth_noise": -1e-3}, "depth_noise"),
        ({"outlier_fraction": 0.9}, "outlier_fraction"),
        ({"outlier_max_offset": 0.001}, "outlier_max_offset"),
        ({"visible_radius": 0.0}, "visible_radius"),
        ({"min_visible_points": 256 * 256 + 1}, "min_visible_points"),
    ],
)
def test_params_validate_rejects(change, word):
    with pytest.raises(ValueError, match=word):
        replace(P, **change).validate()


def test_params_round_trip_through_params_yaml_loader():
    assert from_dict(CloudParams, to_dict(P), "clouds") == P
    raw = to_dict(P) | {"camera_distance": [0.2, 0.4]}  # YAML gives lists
    assert from_dict(CloudParams, raw, "clouds").camera_distance == (0.2, 0.4)


def test_params_class_has_no_defaults():
    with pytest.raises(TypeError):
        CloudParams()  # type: ignore[call-arg]


# --- complete clouds -----------------------------------------------------------------------


def test_complete_cloud_on_surface_and_deterministic():
    mesh = trimesh.creation.box(BOX)
    a = complete_cloud(mesh, 5000, rng(1))
    assert a.shape == (5000, 3) and a.dtype == np.float32
    assert box_surface_distance(a.astype(np.float64), BOX).max() < 1e-6
    np.testing.assert_array_equal(a, complete_cloud(mesh, 5000, rng(1)))
    assert not np.allclose(a, complete_cloud(mesh, 5000, rng(2)))


def test_complete_cloud_on_curved_surface():
    mesh = trimesh.creation.icosphere(subdivisions=2, radius=0.05)
    pts = complete_cloud(mesh, 500, rng(3))
    _, dist, _ = trimesh.proximity.closest_point(mesh, pts)
    assert dist.max() < 1e-6


def test_complete_cloud_area_weighted():
    ext = (0.2, 0.02, 0.02)
    mesh = trimesh.creation.box(ext)
    pts = complete_cloud(mesh, 20000, rng(4)).astype(np.float64)
    on_end = np.isclose(np.abs(pts[:, 0]), 0.1, atol=1e-6)
    big, small = 4 * 0.2 * 0.02, 2 * 0.02 * 0.02
    assert abs(on_end.mean() - small / (big + small)) < 0.01  # 0.0476; sd of the share 0.0015
    # uniform along the long faces too: equal counts in 4 slabs of x
    counts = np.histogram(pts[~on_end, 0], bins=4, range=(-0.1, 0.1))[0]
    assert np.abs(counts / counts.sum() - 0.25).max() < 0.02


# --- partial clouds ------------------------------------------------------------------------


def test_partial_view_of_box_sees_only_camera_facing_faces():
    mesh = trimesh.creation.box(BOX)
    p = replace(P, depth_noise=0.0)
    for seed in range(5):
        v = partial_cloud(mesh, p, rng(seed))
        pts = v.points.astype(np.float64)
        assert len(pts) >= p.min_visible_points and v.points.dtype == np.float32
        assert box_surface_distance(pts, BOX).max() < 1e-6
        facing = np.sum(box_normals(pts, BOX) * (v.camera_position - pts), axis=1)
        assert facing.min() > 0
        # and every face that faces the camera is seen
        seen = {tuple(n) for n in box_normals(pts, BOX)}
        for axis in range(3):
            for s in (-1.0, 1.0):
                n = np.zeros(3)
                n[axis] = s
                if n @ v.camera_position > BOX[axis] / 2 + 0.01:
                    assert tuple(n) in seen


def test_partial_view_of_sphere_is_the_facing_cap():
    r = 0.05
    mesh = trimesh.creation.icosphere(subdivisions=4, radius=r)
    v = partial_cloud(mesh, replace(P, depth_noise=0.0), rng(5))
    pts = v.points.astype(np.float64)
    c = v.camera_position
    cosang = (pts / np.linalg.norm(pts, axis=1, keepdims=True)) @ (c / np.linalg.norm(c))
    # an exact sphere shows the cap cos >= r/|c|; the facets move the rim a little
    assert cosang.min() > r / np.linalg.norm(c) - 0.03
    # the silhouette is reached: seen rays fill the sphere's angular radius to ~1 pixel
    rays = (pts - c) / np.linalg.norm(pts - c, axis=1, keepdims=True)
    off_axis = np.arccos(np.clip(rays @ (-c / np.linalg.norm(c)), -1, 1))
    pixel = np.radians(P.fov_deg) / P.image_size
    assert abs(off_axis.max() - np.arcsin(r / np.linalg.norm(c))) < 1.5 * pixel


def test_partial_depth_noise_along_rays():
    mesh = trimesh.creation.box(BOX)
    v = partial_cloud(mesh, P, rng(6))
    cam = v.camera_position
    true = recast_depth(mesh, cam, v.points)
    assert np.isfinite(true).all()
    err = np.linalg.norm(v.points.astype(np.float64) - cam, axis=1) - true
    assert abs(err.std() / P.depth_noise - 1) < 0.1
    assert abs(err.mean()) < 3 * P.depth_noise / np.sqrt(len(err)) + 1e-5


def test_partial_camera_distance_and_direction():
    mesh = trimesh.creation.box((0.2, 0.2, 0.2))
    p = replace(P, image_size=16, min_visible_points=1)
    cams = np.array([partial_cloud(mesh, p, rng(s)).camera_position for s in range(300)])
    d = np.linalg.norm(cams, axis=1)  # the box's bbox centre is the origin
    lo, hi = p.camera_distance
    assert d.min() >= lo - 1e-12 and d.max() <= hi + 1e-12
    assert d.min() < lo + 0.03 and d.max() > hi - 0.03
    dirs = cams / d[:, None]
    assert np.abs(dirs.mean(0)).max() < 0.15  # uniform on the sphere: mean ~ 0 (sd 0.033)


def test_partial_camera_looks_at_bbox_centre():
    offset = np.array([1.0, -2.0, 0.5])
    mesh = trimesh.creation.box(BOX)
    mesh.apply_translation(offset)
    v = partial_cloud(mesh, P, rng(7))
    lo, hi = P.camera_distance
    assert lo <= np.linalg.norm(v.camera_position - offset) <= hi
    assert len(v.points) > 500


def test_partial_deterministic():
    mesh = trimesh.creation.box(BOX)
    a, b = partial_cloud(mesh, P, rng(8)), partial_cloud(mesh, P, rng(8))
    for f in ("points", "camera_position", "edge_rays", "edge_depths"):
        np.testing.assert_array_equal(getattr(a, f), getattr(b, f))
    c = partial_cloud(mesh, P, rng(9))
    assert not np.allclose(a.camera_position, c.camera_position)


def test_partial_too_little_seen_is_an_error():
    tiny = trimesh.creation.icosphere(subdivisions=2, radius=0.001)
    with pytest.raises(ValueError, match="min_visible_points"):
        partial_cloud(tiny, P, rng(10))
    with pytest.raises(NotVisibleError, match="3 cameras tried"):
        partial_cloud_retry(tiny, P, rng(10), tries=3)
    box = trimesh.creation.box(BOX)
    with pytest.raises(NotVisibleError):
        partial_cloud(box, replace(P, min_visible_points=P.image_size**2), rng(10))


def test_partial_retry_returns_first_success():
    mesh = trimesh.creation.box(BOX)
    a, b = partial_cloud_retry(mesh, P, rng(11)), partial_cloud(mesh, P, rng(11))
    np.testing.assert_array_equal(a.points, b.points)


def test_silhouette_edge_rays_border_the_object():
    mesh = trimesh.creation.box(BOX)
    v = partial_cloud(mesh, P, rng(12))
    assert len(v.edge_rays) > 50
    np.testing.assert_allclose(np.linalg.norm(v.edge_rays, axis=1), 1.0, atol=1e-12)
    # background rays (they miss the object) ...
    cam = v.camera_position
    assert np.isinf(recast_depth(mesh, cam, cam + 0.5 * v.edge_rays)).all()
    # ... right next to hit rays: at most ~1 pixel (fov / size) from a seen point's ray
    hit_dirs = v.points.astype(np.float64) - cam
    hit_dirs /= np.linalg.norm(hit_dirs, axis=1, keepdims=True)
    pixel = np.radians(P.fov_deg) / P.image_size
    nearest = np.arccos(np.clip((v.edge_rays @ hit_dirs.T).max(1), -1, 1))
    assert nearest.max() < 1.5 * pixel
    assert (v.edge_depths >= np.linalg.norm(v.points - cam, axis=1).min() - 0.01).all()


# --- outliers ------------------------------------------------------------------------------


def test_silhouette_outliers_behind_edges_and_off_surface():
    mesh = trimesh.creation.box(BOX)
    v = partial_cloud(mesh, P, rng(13))
    g = rng(14)
    pts = resample(v.points, 2048, g)
    out = add_silhouette_outliers(pts, v, 0.02, 0.05, g)
    assert out.shape == pts.shape and out.dtype == pts.dtype
    changed = np.any(out != pts, axis=1)
    assert changed.sum() == round(0.02 * 2048)
    q = out[changed].astype(np.float64)
    cam = v.camera_position
    dist = np.linalg.norm(q - cam, axis=1)
    u = (q - cam) / dist[:, None]
    match = np.argmax(u @ v.edge_rays.T, axis=1)
    assert ((u * v.edge_rays[match]).sum(1) > 1 - 1e-9).all()  # on an edge ray
    behind = dist - v.edge_depths[match]
    assert behind.min() >= -1e-6 and behind.max() <= 0.05 + 1e-6  # behind the edge hit
    assert (box_surface_distance(q, BOX) > 1e-5).all()  # off the surface ...
    assert not mesh.contains(q).any()  # ... and not inside the solid


def test_silhouette_outliers_noop_without_edges():
    v = partial_cloud(trimesh.creation.box(BOX), P, rng(15))
    v.edge_rays, v.edge_depths = v.edge_rays[:0], v.edge_depths[:0]
    np.testing.assert_array_equal(add_silhouette_outliers(v.points, v, 0.1, 0.05, rng()), v.points)


def test_offset_outliers_go_outward():
    pts = complete_cloud(trimesh.creation.box(BOX), 1000, rng(16)).astype(np.float64)
    out = add_offset_outliers(pts, 0.05, 0.03, rng(17), normals=box_normals(pts, BOX))
    moved = np.any(out != pts, axis=1)
    assert moved.sum() == 50
    r = np.linalg.norm(out[moved] - pts[moved], axis=1)
    assert r.min() >= MIN_OFFSET - 1e-12 and r.max() <= 0.03 + 1e-12
    assert (box_surface_distance(out[moved], BOX) > 0).all()
    assert not trimesh.creation.box(BOX).contains(out[moved]).any()


# --- training examples: what train_generator / train_discriminator really build ------------
# (views.build_views once per object, then views.make_example(..., augment=True) every step)

KAPPA = 4.0


def training_examples(seed: int = 18):
    mesh = trimesh.creation.box(BOX)
    views = build_views(mesh, P, 2, seed)
    g = rng(seed + 1)
    poses = make_pose(random_rotations(5, g), g.normal(size=(5, 3)) * 0.05)
    return (
        mesh,
        views,
        poses,
        [
            make_example(v, P, KAPPA, rng(seed + 2 + i), poses, augment=True)
            for i, v in enumerate(views)
        ],
    )


def in_mesh_frame(ex) -> np.ndarray:
    """The example's points taken back to the mesh frame (undo kappa, centring and rotation)."""
    inv = np.linalg.inv(ex.to_cloud)
    return (ex.points.astype(np.float64) / KAPPA) @ inv[:3, :3].T + inv[:3, 3]


def test_training_views_and_examples_shapes_frames_and_grasps():
    mesh, views, poses, exs = training_examples()
    assert [v.is_partial for v in views] == [False, True, True]
    assert len(views[0].points) == COMPLETE_OVERSAMPLE * P.num_points
    assert box_surface_distance(views[0].points.astype(np.float64), BOX).max() < 1e-6
    np.testing.assert_array_equal(build_views(mesh, P, 2, 18)[1].points, views[1].points)  # seeded
    assert not np.array_equal(views[1].points, views[2].points)  # two different cameras
    for ex in exs:
        assert ex.points.shape == (P.num_points, 3) and ex.points.dtype == np.float32
        np.testing.assert_allclose(ex.points.astype(np.float64).mean(0), 0, atol=1e-5)  # centred
        assert np.abs(ex.to_cloud[:3, :3] - np.eye(3)).max() > 1e-3  # rotation augmentation
        # the grasps went through the same transform as the points, scaled by kappa
        back = from_cloud(ex.to_cloud, state_to_poses(ex.states, KAPPA))
        np.testing.assert_allclose(back[:, :3, 3], poses[:, :3, 3], atol=1e-6)
        np.testing.assert_allclose(back[:, :3, :3], poses[:, :3, :3], atol=1e-5)
    no_aug = make_example(views[0], P, KAPPA, rng(0), poses, augment=False)
    np.testing.assert_array_equal(no_aug.to_cloud[:3, :3], np.eye(3))


def test_training_examples_are_view_points_plus_the_outlier_share():
    _, views, _, exs = training_examples()
    k = round(P.outlier_fraction * P.num_points)
    for v, ex in zip(views, exs):
        pts = in_mesh_frame(ex)
        from_view = cKDTree(v.points.astype(np.float64)).query(pts)[0] < 1e-6
        assert from_view.sum() == P.num_points - k  # every other point is a (resampled) view point
        out = pts[~from_view]
        assert (box_surface_distance(out, BOX) > 1e-5).all()
        if v.is_partial:  # flying pixels: on a silhouette-bordering background ray, behind the edge
            cam = v.partial.camera_position
            dist = np.linalg.norm(out - cam, axis=1)
            u = (out - cam) / dist[:, None]
            match = np.argmax(u @ v.partial.edge_rays.T, axis=1)
            assert ((u * v.partial.edge_rays[match]).sum(1) > 1 - 1e-9).all()
            behind = dist - v.partial.edge_depths[match]
            assert behind.min() >= -1e-6 and behind.max() <= P.outlier_max_offset + 1e-6
        else:  # offset outliers: 5 mm to outlier_max_offset from the surface they left
            nearest = cKDTree(v.points.astype(np.float64)).query(out)[0]
            assert nearest.max() <= P.outlier_max_offset + 1e-6


@pytest.mark.xfail(
    strict=True,
    reason="views.make_example calls add_offset_outliers without normals, so complete-cloud offset "
    "outliers go in a random direction, about half of them into the solid (the module docstring "
    "says outward along the normal's hemisphere). Making them outward (branch next-repro-2) "
    "trained a worse generator in one run (test success 0.211 vs 0.376), but another seed of the "
    "unchanged code gave 0.259 (docs/learning.md 'The replicate'), so the effect is not shown; "
    "the code stays until several seeds measure it, and the docstring changes with the next "
    "training run",
)
def test_training_complete_cloud_offset_outliers_are_outside_the_object():
    mesh, _, _, exs = training_examples()
    pts = in_mesh_frame(exs[0])
    off = box_surface_distance(pts, BOX) > 1e-5
    assert off.sum() == round(P.outlier_fraction * P.num_points)
    assert not mesh.contains(pts[off]).any()


# --- resampling ----------------------------------------------------------------------------


def test_resample_without_and_with_replacement():
    pts = np.arange(30, dtype=np.float32).reshape(10, 3)
    sub = resample(pts, 6, rng(20))
    assert len(np.unique(sub[:, 0])) == 6 and set(sub[:, 0]) <= set(pts[:, 0])
    sup = resample(pts, 25, rng(21))
    assert sup.shape == (25, 3) and set(sup[:, 0]) == set(pts[:, 0])
    np.testing.assert_array_equal(sup, resample(pts, 25, rng(21)))
    with pytest.raises(ValueError):
        resample(pts[:0], 5, rng())


# --- frames --------------------------------------------------------------------------------


def test_rotation_about_mean_moves_points_and_poses_together():
    g = rng(22)
    pts = g.normal(size=(200, 3)) * 0.05 + np.array([0.3, -0.2, 0.1])
    poses = make_pose(random_rotations(7, g), g.normal(size=(7, 3)) * 0.1)
    pts_r, poses_r, T = random_rotation_about_mean(pts, poses, g)
    np.testing.assert_allclose(poses_r, T @ poses, atol=1e-15)
    np.testing.assert_allclose(pts_r.mean(0), pts.mean(0), atol=1e-12)
    assert np.abs(T[:3, :3] - np.eye(3)).max() > 1e-3  # it did rotate
    h = np.c_[pts, np.ones(len(pts))]
    hr = np.c_[pts_r, np.ones(len(pts))]
    before = invert_pose(poses) @ h.T  # every point in every grasp frame
    after = invert_pose(poses_r) @ hr.T
    np.testing.assert_allclose(after, before, atol=1e-12)


def test_rotation_keeps_float32_and_is_uniform():
    pts = np.ones((5, 3), dtype=np.float32)
    assert random_rotation_about_mean(pts, np.eye(4)[None], rng())[0].dtype == np.float32
    g = rng(23)
    Rs = np.array(
        [random_rotation_about_mean(pts, np.eye(4)[None], g)[2][:3, :3] for _ in range(4000)]
    )
    assert np.abs(Rs.mean(0)).max() < 0.05  # Haar: E[R] = 0 (each entry's sd ~0.009)
    assert abs(np.mean(np.trace(Rs, axis1=1, axis2=2)) - 0.0) < 0.1
    angles = np.arccos(np.clip((np.trace(Rs, axis1=1, axis2=2) - 1) / 2, -1, 1))
    # Haar angle density (1 - cos a) / pi: P(a < pi/2) = 1/2 - 1/pi = 0.18
    assert abs((angles < np.pi / 2).mean() - (0.5 - 1 / np.pi)) < 0.03


def test_centre_round_trip():
    g = rng(24)
    pts = g.normal(size=(100, 3)) + np.array([0.5, 1.0, -2.0])
    c, T = centre(pts)
    np.testing.assert_allclose(c.mean(0), 0, atol=1e-14)
    np.testing.assert_allclose(c, pts @ T[:3, :3].T + T[:3, 3], atol=0)
    np.testing.assert_allclose(c + pts.mean(0), pts, atol=1e-14)
    poses = make_pose(random_rotations(3, g), g.normal(size=(3, 3)))
    np.testing.assert_allclose(invert_pose(T) @ (T @ poses), poses, atol=1e-14)
    np.testing.assert_array_equal(T[:3, :3], np.eye(3))
    assert centre(pts.astype(np.float32))[0].dtype == np.float32


# --- visibility and filtering --------------------------------------------------------------


def test_visible_positive_mask():
    vis = np.array([[0, 0, 0], [1, 0, 0]], dtype=np.float32)
    tcp = np.array([[0.02, 0, 0], [0.5, 0, 0], [1, 0.029, 0], [1, 0, 0.031], [0, 0, 0]])
    np.testing.assert_array_equal(
        visible_positive_mask(tcp, vis, 0.03), [True, False, True, False, True]
    )
    assert visible_positive_mask(tcp[:0], vis, 0.03).shape == (0,)
    assert not visible_positive_mask(tcp, vis[:0], 0.03).any()


def test_remove_outliers_drops_far_point_keeps_cluster():
    g = rng(25)
    cluster = g.normal(size=(500, 3)) * 0.003  # ~2 mm spacing, like a real object cloud
    pts = np.vstack([cluster, [[0.1, 0.1, 0.1]]]).astype(np.float32)
    kept, mask = remove_outliers(pts)
    assert mask.shape == (501,) and not mask[-1] and mask[:-1].all()
    np.testing.assert_array_equal(kept, pts[:-1])


def test_remove_outliers_uses_l1_like_graspgen():
    # a point whose 20 neighbours are 1 cm away along the diagonal: L2 mean 0.010 < 0.014,
    # L1 mean 0.0173 >= 0.014
    nb = np.full((20, 3), 0.01 / np.sqrt(3)) + rng(26).normal(size=(20, 3)) * 1e-5
    pts = np.vstack([[[0, 0, 0]], nb])
    assert not remove_outliers(pts)[1][0]
    assert remove_outliers(pts, p=2)[1][0]


def brute_force_keep(pts, k, threshold):
    d = np.abs(pts[:, None] - pts[None]).sum(-1)  # L1
    np.fill_diagonal(d, np.inf)
    k = min(k, len(pts) - 1)
    return np.sort(d, axis=1)[:, :k].mean(1) < threshold


@pytest.mark.parametrize("n", [40, 21, 20, 8])
def test_remove_outliers_matches_brute_force(n):
    pts = rng(n).uniform(0, 0.05, size=(n, 3))
    np.testing.assert_array_equal(remove_outliers(pts)[1], brute_force_keep(pts, 20, 0.014))
    np.testing.assert_array_equal(
        remove_outliers(pts, k=3, threshold=0.01)[1], brute_force_keep(pts, 3, 0.01)
    )


def test_remove_outliers_small_clouds():
    close = np.array([[0, 0, 0], [0.001, 0, 0], [0, 0.001, 0], [0, 0, 0.001]])
    assert remove_outliers(close)[1].all()  # n <= k: the n - 1 others are the neighbours
    far = np.vstack([close, [[0.5, 0, 0]]])
    assert not remove_outliers(far)[1].any()  # the far point drags every mean over 1.4 cm
    assert remove_outliers(close[:1])[1].all()
    assert remove_outliers(close[:0])[0].shape == (0, 3)


# --- what a single view sees: the pinhole model --------------------------------------------


def test_partial_view_pixel_counts_follow_the_pinhole_model():
    """A sphere seen from distance d on the camera axis covers a disc of radius f tan(asin(r/d))
    pixels (f = S/2 / tan(fov/2)); its silhouette's 4-neighbour background ring has ~4 sqrt(2) R
    pixels (the L-infinity length of the circle)."""
    r = 0.05
    mesh = trimesh.creation.icosphere(subdivisions=4, radius=r)
    p = replace(P, depth_noise=0.0)
    f = (p.image_size / 2) / np.tan(np.radians(p.fov_deg) / 2)
    for seed in range(3):
        v = partial_cloud(mesh, p, rng(27 + seed))
        R = f * np.tan(np.arcsin(r / np.linalg.norm(v.camera_position)))
        assert len(v.points) == pytest.approx(np.pi * R**2, rel=0.03)  # facets shave a little
        assert len(v.edge_rays) == pytest.approx(4 * np.sqrt(2) * R, rel=0.06)


def test_partial_view_from_inside_fills_the_image_and_has_no_silhouette():
    """The camera (0.3-0.6 m from the centre) inside a 1 m sphere: every ray hits, there is no
    silhouette, so silhouette outliers leave the points as they are."""
    mesh = trimesh.creation.icosphere(subdivisions=4, radius=1.0)
    p = replace(P, image_size=64, depth_noise=0.0)
    v = partial_cloud(mesh, p, rng(28))
    assert len(v.points) == p.image_size**2 and len(v.edge_rays) == 0
    radius = np.linalg.norm(v.points.astype(np.float64), axis=1)
    assert radius.min() > 0.99 and radius.max() < 1 + 1e-6  # on the (faceted) sphere
    np.testing.assert_array_equal(add_silhouette_outliers(v.points, v, 0.1, 0.05, rng()), v.points)
