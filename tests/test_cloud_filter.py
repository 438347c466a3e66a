import numpy as np
import pytest
import trimesh

from opengraspgen.deploy.cloud_filter import CloudFilterParams, filter_grasps, points_in_boxes
from opengraspgen.grippers import load_description
from opengraspgen.grippers.description import Box
from opengraspgen.se3 import make_pose, random_rotations

PANDA = load_description("franka_panda")
PARAMS = CloudFilterParams(margin=0.002, max_points_inside=0, min_points_between=1)


def cube_cloud(centre, size=0.04, n=3000, seed=0) -> np.ndarray:
    """Surface samples of a cube of edge `size` centred at `centre` (gripper frame at identity)."""
    box = trimesh.creation.box(extents=(size, size, size))
    box.apply_translation(centre)
    pts, _ = trimesh.sample.sample_surface(box, n, seed=seed)
    return np.asarray(pts)


def grasp_centre_z() -> float:
    return float(np.mean(PANDA.pad_z))


def test_a_grasp_around_a_cube_is_kept_and_a_deep_or_empty_one_is_not():
    z = grasp_centre_z()
    pts = cube_cloud((0.0, 0.0, z))  # 4 cm cube between the 8 cm open pads
    good = np.eye(4)
    deep = make_pose(np.eye(3), (0.0, 0.0, 0.05))  # hand pushed 5 cm towards the cube: palm in it
    wide = make_pose(np.eye(3), (0.05, 0.0, 0.0))  # 5 cm to the side: the -x finger cuts the cube
    far = make_pose(np.eye(3), (0.0, 0.0, -0.3))  # 30 cm back: nothing between the pads
    r = filter_grasps(pts, np.stack([good, deep, wide, far]), PANDA, PARAMS)
    assert r.points_inside[0] == 0 and r.points_between[0] > 100
    assert r.points_inside[1] > 0 and r.points_inside[2] > 0
    assert r.points_inside[3] == 0 and r.points_between[3] == 0
    assert r.keep.tolist() == [True, False, False, False]


def test_margin_ignores_points_that_only_graze_a_box():
    box = Box("b", (0.0, 0.0, 0.0), (0.01, 0.01, 0.01))
    pts = np.array([[0.005, 0.005, 0.005], [0.0005, 0.005, 0.005], [0.02, 0.0, 0.0]])
    eye = np.eye(4)[None]
    assert points_in_boxes(pts, eye, (box,), margin=0.0)[0] == 2
    assert points_in_boxes(pts, eye, (box,), margin=0.001)[0] == 1  # 0.5 mm deep: within the margin


def test_counts_and_verdicts_follow_a_rigid_motion_of_cloud_and_grasps():
    rng = np.random.default_rng(1)
    z = grasp_centre_z()
    pts = cube_cloud((0.0, 0.0, z), seed=1)
    known = np.stack(
        [  # as in the first test: around the cube, palm in it, finger in it, empty
            np.eye(4),
            make_pose(np.eye(3), (0.0, 0.0, 0.05)),
            make_pose(np.eye(3), (0.05, 0.0, 0.0)),
            make_pose(np.eye(3), (0.0, 0.0, -0.3)),
        ]
    )
    # the known-good grasp turned about its approach axis (z) keeps the cube between the pads
    rolled = make_pose(np.array([[0.0, -1, 0], [1, 0, 0], [0, 0, 1]]), (0.0, 0.0, 0.0))
    scattered = make_pose(random_rotations(30, rng), rng.normal(size=(30, 3)) * 0.03)
    poses = np.concatenate([known, rolled[None], scattered])
    T = make_pose(random_rotations(1, rng)[0], rng.normal(size=3))
    a = filter_grasps(pts, poses, PANDA, PARAMS)
    b = filter_grasps(pts @ T[:3, :3].T + T[:3, 3], T[None] @ poses, PANDA, PARAMS)
    assert np.array_equal(a.points_inside, b.points_inside)
    assert np.array_equal(a.points_between, b.points_between)
    assert np.array_equal(a.keep, b.keep)
    assert a.keep[:5].tolist() == [True, False, False, False, True]
    # keep is exactly "nothing inside the open gripper and something between the pads"
    assert np.array_equal(a.keep, (a.points_inside == 0) & (a.points_between >= 1))
    # the random poses (within ~3 cm of the cube, random orientations) hit both ways of failing
    rand = slice(5, None)
    inside, between = a.points_inside[rand], a.points_between[rand]
    assert (inside > 0).any() and ((inside == 0) & (between == 0)).any()


def test_chunking_does_not_change_the_counts():
    rng = np.random.default_rng(2)
    pts = cube_cloud((0.0, 0.0, grasp_centre_z()), seed=2)
    poses = make_pose(random_rotations(150, rng), rng.normal(size=(150, 3)) * 0.03)  # > 2 chunks
    all_at_once = points_in_boxes(pts, poses, PANDA.open_collision_boxes())
    one_by_one = np.array(
        [points_in_boxes(pts, p[None], PANDA.open_collision_boxes())[0] for p in poses]
    )
    assert np.array_equal(all_at_once, one_by_one)
    assert all_at_once.max() > 0 and all_at_once.min() == 0


def test_bad_input_is_refused():
    with pytest.raises(ValueError, match="points"):
        points_in_boxes(np.zeros((5, 2)), np.eye(4)[None], PANDA.open_collision_boxes())
    with pytest.raises(ValueError, match="poses"):
        points_in_boxes(np.zeros((5, 3)), np.eye(4), PANDA.open_collision_boxes())
    with pytest.raises(ValueError, match="margin"):
        filter_grasps(np.zeros((5, 3)), np.eye(4)[None], PANDA, CloudFilterParams(-1.0, 0, 1))
