"""The evaluation's objects on a table (evaluation.table): pose, clouds, scene, table collisions."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh
import yaml

from opengraspgen.config import from_dict
from opengraspgen.evaluation.table import (
    CONTACT,
    stable_pose,
    table_collisions,
    table_unit,
)
from opengraspgen.grippers import load_description
from opengraspgen.pointcloud import CloudParams
from tests.helpers import ROOT
from tests.test_scene import grasp

GRIPPER = load_description("franka_panda")
KAPPA = 4.0


def clouds() -> CloudParams:
    """The default clouds, smaller (512 points, a 96-pixel camera)."""
    base = yaml.safe_load((ROOT / "params.yaml").read_text())["clouds"]
    return from_dict(CloudParams, {**base, "num_points": 512, "image_size": 96}, "clouds")


@pytest.fixture(scope="module")
def brick():
    """A 12 x 6 x 3 cm box turned off its axes and shifted: it must come to rest on a big face."""
    m = trimesh.creation.box((0.12, 0.06, 0.03))
    T = trimesh.transformations.rotation_matrix(0.7, [1, 2, 3])
    T[:3, 3] = [0.3, -0.2, 0.1]
    m.apply_transform(T)
    return m


def world(points: np.ndarray, T: np.ndarray) -> np.ndarray:
    return points @ T[:3, :3].T + T[:3, 3]


def test_the_stable_pose_stands_the_object_on_its_largest_face(brick):
    T = stable_pose(brick)
    placed = brick.copy()
    placed.apply_transform(T)
    lo, hi = placed.bounds
    assert lo[2] == pytest.approx(0.0, abs=1e-9)
    assert hi[2] == pytest.approx(0.03, abs=1e-6)  # lying flat, the 3 cm side up
    assert (lo[:2] + hi[:2]) == pytest.approx([0.0, 0.0], abs=1e-9)


@pytest.mark.parametrize("kind", ["complete", "partial"])
def test_the_cloud_is_the_object_above_the_table_and_the_scene_holds_the_table(brick, kind):
    u = table_unit(brick, kind, clouds(), KAPPA, seed=3)
    to_mesh = np.linalg.inv(u.ex.to_cloud)
    pts = world(u.ex.points.astype(np.float64) / KAPPA, to_mesh)  # back in the mesh frame
    assert np.abs(trimesh.proximity.signed_distance(brick, pts)).max() < 0.01  # noise only
    assert world(pts, u.pose)[:, 2].min() > CONTACT  # the face it stands on is not seen
    scene_z = world(u.scene, u.pose)[:, 2]
    on_table = np.abs(scene_z) < 0.01
    assert on_table.sum() > 100  # the camera sees the table around the object
    # the cloud's frame is the world's (the table's), centred: its z axis is the table normal
    assert u.ex.to_cloud[:3, :3] @ np.linalg.inv(u.pose[:3, :3]) == pytest.approx(np.eye(3))
    again = table_unit(brick, kind, clouds(), KAPPA, seed=3)
    assert np.array_equal(again.ex.points, u.ex.points)  # seeded


def level_grasp(tilt: float = 0.0, tcp_height: float = 0.05) -> np.ndarray:
    """A horizontal grasp (approach along world +x, closing along world y) with its TCP at
    tcp_height, its approach tilted up by `tilt` rad (it comes from below the TCP's level)."""
    R = np.array([[0.0, 0, 1], [1, 0, 0], [0, 1, 0]])  # columns: x -> y, y -> z, z -> x (world)
    R = trimesh.transformations.rotation_matrix(-tilt, [0, 1, 0])[:3, :3] @ R
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = [-0.05, 0.0, tcp_height] - R @ np.asarray(GRIPPER.grasp_center, float)
    return T


def test_grasps_through_under_or_approaching_through_the_table_collide(brick):
    T = stable_pose(brick)
    to_mesh = np.linalg.inv(T)
    cases = {  # world-frame grasp: collides with the table
        "from above, high": (grasp(True, 0.20), False),
        "from above, fingertips through the table": (grasp(True, 0.005), True),
        "from below": (grasp(False, 0.015), True),
        "horizontal, 5 cm up": (level_grasp(), False),
    }
    poses = np.stack([to_mesh @ P for P, _ in cases.values()])  # the mesh frame, as simulated
    assert table_collisions(poses, T, GRIPPER).tolist() == [h for _, h in cases.values()]
    # the approach: tilted up by 0.1 rad, the gripper clears the table at the grasp, but the
    # last 30 cm it travels to get there pass under the table top
    tilted = (to_mesh @ level_grasp(0.1))[None]
    assert not table_collisions(tilted, T, GRIPPER, approach=0.0)[0]
    assert table_collisions(tilted, T, GRIPPER, approach=0.3)[0]
    assert not table_collisions((to_mesh @ level_grasp())[None], T, GRIPPER, approach=0.3)[0]
    assert table_collisions(np.zeros((0, 4, 4)), T, GRIPPER).shape == (0,)
