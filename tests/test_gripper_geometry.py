import numpy as np
import pytest
import trimesh
from scipy.spatial import cKDTree

from opengraspgen.grippers import load_description
from opengraspgen.grippers.geometry import (
    DEFAULT_SPACING,
    MeshGeometry,
    _box_frames,
    _box_sdf,
    closing_region_points,
    open_gripper_clearance,
    surface_grid,
)
from opengraspgen.se3 import make_pose, random_rotations

PANDA = load_description("franka_panda")
FINGER_INNER_X = PANDA.finger.lo[0]  # 0.0399: inner face of the open +x finger


def slab_beside_finger(gap: float) -> trimesh.Trimesh:
    """A 20 x 10 x 10 mm box whose +x face is `gap` short of the open +x finger's inner face
    (negative gap = pushed into the finger), centred at y=0, z=0.1 of the gripper frame."""
    face = FINGER_INNER_X - gap
    box = trimesh.creation.box(extents=(0.02, 0.01, 0.01))
    box.apply_translation((face - 0.01, 0.0, 0.1))
    return box


def test_clearance_of_a_known_gap_and_penetration():
    eye = np.eye(4)[None]
    gap = open_gripper_clearance(slab_beside_finger(0.003), eye, PANDA)[0]
    depth = open_gripper_clearance(slab_beside_finger(-0.002), eye, PANDA)[0]
    assert gap == pytest.approx(0.003, abs=1e-9)
    assert depth == pytest.approx(-0.002, abs=1e-9)


def test_clearance_is_invariant_under_a_rigid_motion_of_both():
    rng = np.random.default_rng(3)
    mesh = slab_beside_finger(0.003)
    T = make_pose(random_rotations(1, rng)[0], rng.normal(size=3) * 0.1)
    moved = mesh.copy()
    moved.apply_transform(T)
    assert open_gripper_clearance(moved, T[None], PANDA)[0] == pytest.approx(0.003, abs=1e-9)


def test_gripper_wholly_inside_a_big_solid_is_negative():
    big = trimesh.creation.box(extents=(0.6, 0.6, 0.6))  # every gripper box is deep inside
    # coarse samples keep this fast; the containment logic does not depend on them
    c = open_gripper_clearance(big, np.eye(4)[None], PANDA, spacing=0.005)
    # the nearest box (a finger tip, z = 0.1122) is ~0.19 m from the surface: depth > gap + width
    assert c[0] < -0.19


def test_far_away_object_has_its_distance():
    ball = trimesh.creation.icosphere(subdivisions=3, radius=0.02)
    ball.apply_translation((0.0, 0.0, 0.1122 + 0.05 + 0.02))  # 5 cm beyond the fingertips
    c = open_gripper_clearance(ball, np.eye(4)[None], PANDA)[0]
    # fingertip boxes are off-axis (|x| >= 0.0399), so the gap is a little more than 5 cm
    expected = np.hypot(FINGER_INNER_X, 0.05 + 0.02) - 0.02
    assert c == pytest.approx(expected, abs=1e-3)


def test_branch_and_bound_equals_brute_force_over_all_samples():
    rng = np.random.default_rng(0)
    mesh = trimesh.creation.annulus(r_min=0.02, r_max=0.03, height=0.05)
    geo = MeshGeometry(mesh)
    # poses scattered around the object: some colliding, some clear, some far
    n = 40
    R = random_rotations(n, rng)
    mid = rng.normal(size=(n, 3)) * 0.03
    poses = make_pose(R, mid - R @ np.array([0, 0, 0.1]))
    fast = geo.clearance(poses, PANDA)
    boxes = PANDA.open_collision_boxes()
    frames = _box_frames(poses, boxes)
    brute = np.empty(n)
    for i in range(n):
        pb = np.repeat(np.arange(i * len(boxes), (i + 1) * len(boxes)), len(geo.points))
        brute[i] = _box_sdf(frames[pb], np.tile(geo.points, (len(boxes), 1))).min()
    clear = brute >= 0
    assert (~clear).sum() > 3 and clear.sum() > 3  # the test covers both signs
    # gaps: exactly the minimum over the samples (no box fits inside the 1 cm wall, so the
    # containment correction never applies); depths: within the promised 10 %
    np.testing.assert_allclose(fast[clear], brute[clear], atol=1e-12)
    assert np.all(fast[~clear] >= brute[~clear] - 1e-12)
    assert np.all(fast[~clear] <= brute[~clear] / 1.1 + 1e-12)
    # capped and early-stopping queries agree with the full one where they promise to
    capped = geo.clearance(poses, PANDA, cap=0.01)
    np.testing.assert_allclose(capped[clear], np.minimum(fast, 0.01)[clear], atol=1e-12)
    np.testing.assert_array_equal(geo.collides(poses, PANDA, 0.002), fast < 0.002)


def test_surface_samples_cover_the_surface_to_the_stated_radius():
    rng = np.random.default_rng(1)
    # slivers and big faces both: a long thin box and a coarse sphere
    sliver_box = trimesh.creation.box(extents=(0.12, 0.004, 0.03))
    for mesh in (sliver_box, trimesh.creation.icosphere(1, 0.04)):
        pts = surface_grid(mesh, DEFAULT_SPACING)
        probe, _ = trimesh.sample.sample_surface(mesh, 20000, seed=int(rng.integers(1 << 31)))
        gap, _ = cKDTree(pts).query(probe)
        assert gap.max() <= DEFAULT_SPACING / np.sqrt(2) + 1e-12


def test_closing_region_count_and_shapes():
    mesh = trimesh.creation.box(extents=(0.03, 0.01, 0.01))
    mesh.apply_translation((0, 0, 0.1))  # between the open pads
    away = np.eye(4)
    away[2, 3] = -0.3  # gripper moved 30 cm back
    poses = np.stack([np.eye(4), away, np.eye(4)])
    counts = closing_region_points(mesh, poses, PANDA)
    assert counts.shape == (3,) and counts.dtype.kind == "i"
    assert counts[1] == 0 and counts[0] == counts[2] > 0
    # exact: the number of samples inside the region, counted directly
    geo = MeshGeometry(mesh)
    r = PANDA.closing_region()
    inside = np.all((geo.points >= np.array(r.lo)) & (geo.points <= np.array(r.hi)), axis=1)
    assert counts[0] == inside.sum()
    np.testing.assert_array_equal(geo.closing_region_empty(poses, PANDA), [False, True, False])


def test_refuses_a_mesh_that_needs_too_many_samples():
    millimetres = trimesh.creation.box(extents=(50.0, 40.0, 60.0))  # a box in mm read as metres
    with pytest.raises(ValueError, match="metres"):
        MeshGeometry(millimetres)


def test_vectorised_shapes_and_bad_input():
    mesh = slab_beside_finger(0.003)
    geo = MeshGeometry(mesh)
    poses = np.repeat(np.eye(4)[None], 5, axis=0)
    poses[2, 0, 3] = 0.5  # one pose far away
    c = geo.clearance(poses, PANDA)
    assert c.shape == (5,)
    one_by_one = np.array([geo.clearance(p[None], PANDA)[0] for p in poses])
    np.testing.assert_array_equal(c, one_by_one)
    assert geo.clearance(np.zeros((0, 4, 4)), PANDA).shape == (0,)
    with pytest.raises(ValueError, match="shape"):
        geo.clearance(np.eye(4), PANDA)
