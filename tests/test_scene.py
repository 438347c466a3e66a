"""Grasps checked against the scene (deploy.scene): the table and the neighbours."""

from __future__ import annotations

import json

import numpy as np
import pytest
import trimesh
from typer.testing import CliRunner

from opengraspgen.deploy.grasp_service import Limits, RequestError, parse_infer
from opengraspgen.deploy.infer import app
from opengraspgen.deploy.scene import DEFAULT, SceneParams, crop_scene, scene_keep, swept_boxes
from opengraspgen.grippers import load_description
from tests.helpers import infer_args

GRIPPER = load_description("franka_panda")
TABLE_Z = 0.0


def table(half=0.3, step=0.004) -> np.ndarray:
    g = np.arange(-half, half + 1e-9, step)
    x, y = np.meshgrid(g, g)
    return np.c_[x.ravel(), y.ravel(), np.full(x.size, TABLE_Z)]


def grasp(approach_down: bool, tcp_height: float, x: float = 0.0) -> np.ndarray:
    """A pose whose TCP is at (x, 0, tcp_height), approaching along world -z (down) or +z (up)."""
    T = np.eye(4)
    if approach_down:  # gripper +z -> world -z: a half turn about x
        T[:3, :3] = np.diag([1.0, -1.0, -1.0])
    T[:3, 3] = [x, 0.0, tcp_height] - T[:3, :3] @ np.asarray(GRIPPER.grasp_center, float)
    return T


def lowest_point(poses: np.ndarray, approach: float = 0.0) -> np.ndarray:
    """(G,) the lowest world z of any corner of the open gripper's boxes (and their sweep)."""
    out = []
    for T in poses:
        zs = [
            (T[:3, :3] @ np.array([x, y, z]) + T[:3, 3])[2]
            for b in swept_boxes(GRIPPER, approach)
            for x in (b.lo[0], b.hi[0])
            for y in (b.lo[1], b.hi[1])
            for z in (b.lo[2], b.hi[2])
        ]
        out.append(min(zs))
    return np.array(out)


def test_grasps_through_or_under_the_table_are_dropped():
    poses = np.stack(
        [
            grasp(True, 0.15),  # from above, high: clear
            grasp(True, 0.01),  # from above, the fingertips through the table top
            grasp(False, 0.05),  # from below: the palm under the table
            grasp(True, 0.15, x=0.5),  # from above, beside the table's edge: clear
        ]
    )
    keep = scene_keep(table(), poses, GRIPPER)
    assert keep.tolist() == [True, False, False, True]
    assert (lowest_point(poses[keep]) >= TABLE_Z).all()


def test_the_approach_counts_not_only_the_final_pose():
    # a bar 2 cm behind the gripper's back at the grasp: clear at the grasp, hit on the way in
    T = grasp(True, 0.0)
    back = min(b.lo[2] for b in GRIPPER.open_collision_boxes())  # gripper z of its back
    behind = T[:3, :3] @ np.array([0.0, 0.0, back - 0.02]) + T[:3, 3]
    bar = behind + np.c_[np.linspace(-0.05, 0.05, 50), np.zeros((50, 2))]
    assert scene_keep(bar, T[None], GRIPPER, SceneParams(approach=0.0)).all()
    assert not scene_keep(bar, T[None], GRIPPER, SceneParams(approach=0.05)).any()


def test_crop_keeps_what_a_grasp_can_reach_and_changes_nothing():
    rng = np.random.default_rng(0)
    poses = np.stack(
        [
            grasp(bool(rng.random() < 0.5), rng.uniform(0, 0.2), rng.uniform(-0.2, 0.2))
            for _ in range(40)
        ]
    )
    scene = np.r_[table(half=1.0, step=0.01), [[3.0, 0, 0], [0, -2.0, 0.1]]]
    near = crop_scene(scene, poses, GRIPPER, DEFAULT)
    assert 0 < len(near) < len(scene) and not (np.abs(near) > 1.5).any()
    np.testing.assert_array_equal(
        scene_keep(near, poses, GRIPPER), scene_keep(scene, poses, GRIPPER)
    )
    assert scene_keep(np.zeros((0, 3)), grasp(True, 0.1)[None], GRIPPER).all()


def test_the_server_takes_scene_point_cloud_and_names_it_when_bad():
    limits = Limits(max_points=10_000, max_num_grasps=1000, timeout_s=5.0)
    pts = np.zeros((100, 3), np.float32)
    assert parse_infer({"point_cloud": pts}, limits).scene is None  # GraspGen's request
    r = parse_infer({"point_cloud": pts, "scene_point_cloud": table()[:500]}, limits)
    assert r.scene.shape == (500, 3) and r.scene.dtype == np.float32
    with pytest.raises(RequestError, match="^scene_point_cloud must be \\(N, 3\\)"):
        parse_infer({"point_cloud": pts, "scene_point_cloud": np.zeros((5, 2))}, limits)


def test_infer_scene_drops_grasps_through_the_table(tmp_path, ckpt):
    box = trimesh.creation.box([0.05, 0.05, 0.12])
    box.apply_translation([0, 0, 0.06])  # resting on the table top z = 0
    obj = tmp_path / "box.npy"
    np.save(obj, np.asarray(trimesh.sample.sample_surface(box, 3000, seed=0)[0], np.float32))
    scene = tmp_path / "scene.npy"  # a table wider than any untrained grasp strays
    np.save(scene, table(half=0.8, step=0.01).astype(np.float32))
    out = tmp_path / "out"
    # the cloud filter off: what the scene check drops is then all that is dropped (untrained
    # networks put most grasps where the cloud alone already rules them out)
    args = infer_args(obj, out, ckpt, "--scene", str(scene), "--no-cloud-filter")
    r = CliRunner().invoke(app, [*args, "--samples", "200", "--guide-steps", "0"])
    assert r.exit_code == 0, r.output
    dropped = int(r.output.split(" more hit the scene")[0].rsplit("; ", 1)[1])
    poses = np.asarray(json.loads((out / "grasps.json").read_text())["poses"]).reshape(-1, 4, 4)
    assert dropped > 0 and len(poses) >= 10
    # what it guarantees: no kept grasp holds a table point in its open gripper or approach
    assert scene_keep(np.load(scene), poses, GRIPPER).all()
    # (untrained networks place grasps anywhere, under the table too, where no table point is
    # seen: the table geometry is test_grasps_through_or_under_the_table_are_dropped's, and the
    # trained models on objects resting on a table are experiments/scene.py's)
    assert (out / "grasps.png").is_file() and "scene" in (out / "grasps.html").read_text()


def test_the_guided_sampler_keeps_more_grasps_clear_of_the_scene(ckpt):
    """predict's guide_steps: grasps whose predicted end pose hits the table are re-drawn from
    those that clear it during the last reverse steps, so fewer are dropped after."""
    from opengraspgen.deploy.predictor import SCENE_GUIDE_STEPS, GraspPredictor

    pred = GraspPredictor.load(ckpt / "gen", ckpt / "disc")
    box = trimesh.creation.box([0.05, 0.05, 0.12])
    box.apply_translation([0, 0, 0.06])
    pts = np.asarray(trimesh.sample.sample_surface(box, 3000, seed=0)[0], np.float32)
    surroundings = table(half=0.8, step=0.01)
    kept = {}
    for steps in (0, None):  # None: the default with a scene
        p = pred.predict(
            pts, 200, seed=0, scene=(surroundings, GRIPPER, DEFAULT), guide_steps=steps
        )
        assert scene_keep(surroundings, p.poses, GRIPPER).all()
        kept[steps] = len(p.poses)
    assert SCENE_GUIDE_STEPS > 0 and kept[None] > kept[0] + 20, kept
    for bad in (-1, pred.generator.num_steps):
        with pytest.raises(ValueError, match="guide_steps"):
            pred.predict(pts, 50, guide_steps=bad)
