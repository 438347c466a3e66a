"""Inference I/O: reading clouds and meshes, clear errors for bad input, outputs in the input
frame, and the CLI's files."""

from __future__ import annotations

import functools
import json

import numpy as np
import pytest
import torch
import trimesh
import yaml
from typer.testing import CliRunner

from opengraspgen.deploy.align import DEFAULT as ALIGN
from opengraspgen.deploy.align import align_grasps
from opengraspgen.deploy.cloud_filter import DEFAULT, filter_grasps
from opengraspgen.deploy.cloud_io import InputError, load_points
from opengraspgen.deploy.infer import app
from opengraspgen.deploy.predictor import GraspPredictor
from opengraspgen.deploy.refine import DEFAULT as REFINE
from opengraspgen.deploy.refine import refine_grasps
from opengraspgen.grippers import load_description
from opengraspgen.learning.views import cloud_example
from opengraspgen.model.state import poses_to_state
from opengraspgen.pointcloud import resample
from tests.helpers import cli_args, infer_args, save_small_networks


def test_reads_every_cloud_format(tmp_path):
    pts = np.random.default_rng(0).uniform(-0.05, 0.05, (300, 3))
    np.save(tmp_path / "c.npy", pts)
    np.savetxt(tmp_path / "c.xyz", pts)
    header = "VERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\nWIDTH 300\nHEIGHT 1\nPOINTS 300\n"
    (tmp_path / "a.pcd").write_text(
        header + "DATA ascii\n" + "\n".join(" ".join(map(str, p)) for p in pts)
    )
    (tmp_path / "b.pcd").write_bytes(
        (header + "DATA binary\n").encode() + pts.astype("<f4").tobytes()
    )
    trimesh.PointCloud(pts).export(tmp_path / "c.ply")
    for name, tol in (
        ("c.npy", 0),
        ("c.xyz", 1e-12),
        ("a.pcd", 1e-12),
        ("b.pcd", 1e-7),
        ("c.ply", 1e-7),
    ):
        got, mesh = load_points(tmp_path / name)
        assert mesh is None and got.shape == (300, 3), name
        assert np.abs(got - pts).max() <= tol, name


def test_mesh_input_becomes_surface_samples(tmp_path):
    trimesh.creation.box((0.05, 0.04, 0.12)).export(tmp_path / "box.obj")
    pts, mesh = load_points(tmp_path / "box.obj", mesh_points=1000)
    assert mesh is not None and pts.shape == (1000, 3)
    assert np.abs(np.abs(pts).max(0) - [0.025, 0.02, 0.06]).max() < 1e-3


@pytest.mark.parametrize(
    "make, match",
    [
        (lambda p: p.write_bytes(b""), "empty"),
        (lambda p: np.save(p, np.full((200, 3), np.nan)), "NaN"),
        (lambda p: np.save(p, np.zeros((10, 3)) + np.arange(10)[:, None] * 0.01), "only 10 points"),
        (
            lambda p: np.save(p, np.random.default_rng(0).uniform(-50, 50, (300, 3))),
            "--scale 0.001",
        ),
        (lambda p: np.save(p, np.zeros((300, 2))), r"\(N, 3\)"),
    ],
)
def test_bad_input_says_what_to_do(tmp_path, make, match):
    p = tmp_path / "bad.npy"
    make(p)
    with pytest.raises(InputError, match=match):
        load_points(p)


def test_predictions_are_in_the_input_frame(ckpt):
    pred = GraspPredictor.load(ckpt / "gen", ckpt / "disc")
    pts = np.random.default_rng(1).uniform(-0.04, 0.04, (400, 3))
    a = pred.predict(pts, n_samples=32, top_k=10, remove_outliers=False, seed=3)
    shift = np.array([0.3, -0.2, 0.5])
    b = pred.predict(pts + shift, n_samples=32, top_k=10, remove_outliers=False, seed=3)
    assert a.poses.shape == (10, 4, 4)
    assert np.all(np.diff(a.scores) <= 0) and np.all((a.scores >= 0) & (a.scores <= 1))
    assert np.allclose(b.poses[:, :3, 3], a.poses[:, :3, 3] + shift, atol=1e-5)
    assert np.allclose(b.poses[:, :3, :3], a.poses[:, :3, :3], atol=1e-5)
    c = pred.predict(pts, n_samples=32, threshold=float(a.scores[2]), remove_outliers=False, seed=3)
    assert np.all(c.scores >= a.scores[2]) and len(c.scores) >= 3


def test_cli_writes_every_format(ckpt, tmp_path):
    np.save(tmp_path / "obj.npy", np.random.default_rng(2).uniform(-0.04, 0.04, (500, 3)))
    flags = ("--no-pictures", "--no-remove-outliers", "--no-cloud-filter")
    opts = [*cli_args(samples=20, top_k=5), *flags]
    res = CliRunner().invoke(app, infer_args(tmp_path / "obj.npy", tmp_path / "o", ckpt, *opts))
    assert res.exit_code == 0, res.output
    g = json.loads((tmp_path / "o/grasps.json").read_text())
    assert (
        len(g["poses"]) == 5
        and np.array(g["poses"]).shape == (5, 4, 4)
        and g["scores"] == sorted(g["scores"], reverse=True)
    )
    z = np.load(tmp_path / "o/grasps.npz")
    assert np.allclose(z["poses"], g["poses"]) and np.allclose(z["scores"], g["scores"])
    isaac = yaml.safe_load((tmp_path / "o/grasps_isaac.yaml").read_text())
    assert isaac["format"] == "isaac_grasp" and len(isaac["grasps"]) == 5
    q = isaac["grasps"]["grasp_0"]["orientation"]
    assert abs(q["w"] ** 2 + sum(v * v for v in q["xyz"]) - 1) < 1e-9
    gg = json.loads((tmp_path / "o/grasps_graspgen.json").read_text())
    assert np.allclose(gg["grasps"]["transforms"], g["poses"])
    surf = trimesh.sample.sample_surface(trimesh.creation.box((0.05, 0.04, 0.12)), 2000, seed=0)[0]
    np.save(tmp_path / "surf.npy", surf)  # dense enough to survive outlier removal
    pic = CliRunner().invoke(
        app, infer_args(tmp_path / "surf.npy", tmp_path / "p", ckpt, "--samples", "20")
    )
    assert pic.exit_code == 0, pic.output
    assert (tmp_path / "p/grasps.png").stat().st_size > 10_000 and (
        tmp_path / "p/grasps.html"
    ).is_file()
    bad = CliRunner().invoke(app, [str(tmp_path / "missing.ply"), "--out", str(tmp_path / "x")])
    assert bad.exit_code == 2 and "missing.ply" in bad.output
    opts = [*cli_args(gripper="robotiq_2f_140"), "--no-pictures"]
    wrong = CliRunner().invoke(app, infer_args(tmp_path / "surf.npy", tmp_path / "w", ckpt, *opts))
    assert wrong.exit_code == 2 and "trained for 'franka_panda'" in wrong.output


def test_cloud_filter_drops_exactly_the_grasps_it_flags(ckpt):
    pred = GraspPredictor.load(ckpt / "gen", ckpt / "disc")
    panda = load_description("franka_panda")
    pts = trimesh.sample.sample_surface(trimesh.creation.box((0.04, 0.04, 0.04)), 600, seed=0)[
        0
    ].astype(np.float32)
    a = pred.predict(pts, n_samples=64, remove_outliers=False, seed=3)
    b = pred.predict(
        pts, n_samples=64, remove_outliers=False, seed=3, cloud_filter=(panda, DEFAULT)
    )
    keep = filter_grasps(pts, a.poses, panda, DEFAULT).keep
    assert a.filtered_out == 0 and b.filtered_out == int((~keep).sum()) > 0
    assert np.array_equal(b.poses, a.poses[keep]) and np.array_equal(b.scores, a.scores[keep])


def _dense_cloud(ckpt):
    """A dense random cloud 0.6 m wide and `predict` on it, the sampling fixed (further keywords:
    GraspPredictor.predict's); it uses the whole cloud, not a down-sample (that is tested apart)."""
    pred = GraspPredictor.load(ckpt / "gen", ckpt / "disc")
    pts = np.random.default_rng(4).uniform(-0.3, 0.3, (20000, 3)).astype(np.float32)
    pred.max_points = len(pts)
    return pts, functools.partial(pred.predict, pts, n_samples=64, remove_outliers=False, seed=3)


def test_refine_moves_the_sampled_grasps_before_they_are_scored(ckpt):
    panda = load_description("franka_panda")
    # an untrained generator spreads its grasps over ~0.5 m: a dense cloud there puts points
    # between the pads of many of them, so centring moves them
    pts, predict = _dense_cloud(ckpt)
    raw = predict()
    ref = predict(refine=(panda, REFINE))
    # the same samples, each refined against the cloud (refinement is per grasp), re-ordered by
    # the scores of where they now are
    want = refine_grasps(pts, raw.poses, panda, REFINE).poses
    match = [int(np.argmin(np.abs(want[:, :3, :3] - P[:3, :3]).sum((1, 2)))) for P in ref.poses]
    assert sorted(match) == list(range(len(want)))
    np.testing.assert_allclose(ref.poses, want[match], atol=1e-9)
    assert (np.linalg.norm(want[:, :3, 3] - raw.poses[:, :3, 3], axis=1) > 1e-6).any()
    assert not np.allclose(np.sort(ref.scores), np.sort(raw.scores))


def test_align_turns_the_sampled_grasps_before_they_are_scored(ckpt):
    panda = load_description("franka_panda")
    pts, predict = _dense_cloud(ckpt)
    raw = predict()
    al = predict(align=(panda, ALIGN))
    r = align_grasps(pts, raw.poses, panda, ALIGN)
    assert (r.yaw != 0).any()  # the random cloud's normals turn some grasps
    match = [int(np.argmin(np.abs(r.poses - P).sum((1, 2)))) for P in al.poses]
    assert sorted(match) == list(range(len(r.poses)))
    np.testing.assert_allclose(al.poses, r.poses[match], atol=1e-9)


def test_inference_samples_as_the_evaluation_does(ckpt):
    """make infer's default noise scale is the evaluate stage's (params.yaml), so the measured
    numbers are those of the default inference; the scale reaches the sampler."""
    from pathlib import Path

    from opengraspgen.config import load_section
    from opengraspgen.deploy.predictor import NOISE_SCALE
    from opengraspgen.evaluation.evaluate import EvaluateParams

    params = Path(__file__).resolve().parents[1] / "params.yaml"
    assert load_section(params, "evaluate", EvaluateParams).noise_scale == NOISE_SCALE < 1
    pred = GraspPredictor.load(ckpt / "gen", ckpt / "disc")
    pts = trimesh.sample.sample_surface(trimesh.creation.box((0.04, 0.04, 0.04)), 600, seed=0)[
        0
    ].astype(np.float32)
    kw = {"n_samples": 64, "remove_outliers": False, "seed": 3}
    default, cold = pred.predict(pts, **kw), pred.predict(pts, noise_scale=NOISE_SCALE, **kw)
    trained = pred.predict(pts, noise_scale=1.0, **kw)
    assert np.array_equal(default.poses, cold.poses)
    assert not np.allclose(np.sort(trained.scores), np.sort(cold.scores))


def test_predict_samples_in_the_evaluations_steps(ckpt):
    """make infer samples in at most the evaluate stage's `sample_steps` reverse steps (what the
    evaluation measured), the same for sample_on_generator; a checkpoint trained at fewer
    timesteps is sampled at all of them, and fewer steps draw other grasps."""
    from pathlib import Path

    from opengraspgen.config import load_section
    from opengraspgen.deploy.predictor import SAMPLE_STEPS
    from opengraspgen.evaluation.evaluate import EvaluateParams
    from opengraspgen.learning.sample_on_generator import SampleParams

    params = Path(__file__).resolve().parents[1] / "params.yaml"
    assert load_section(params, "evaluate", EvaluateParams).sample_steps == SAMPLE_STEPS > 0
    assert load_section(params, "sample_on_generator", SampleParams).sample_steps == SAMPLE_STEPS
    pred = GraspPredictor.load(ckpt / "gen", ckpt / "disc")
    T = pred.generator.num_steps
    assert pred.generator.reverse_steps(SAMPLE_STEPS) is None or SAMPLE_STEPS < T
    pts = trimesh.sample.sample_surface(trimesh.creation.box((0.04, 0.04, 0.04)), 600, seed=0)[
        0
    ].astype(np.float32)
    kw = {"n_samples": 64, "remove_outliers": False, "seed": 3}
    steps = []
    every = pred.predict(pts, sample_steps=0, timings=None, **kw)
    assert np.array_equal(pred.predict(pts, sample_steps=T, **kw).poses, every.poses)
    fewer = pred.predict(pts, sample_steps=max(1, T // 2), **kw)
    assert not np.allclose(fewer.poses, every.poses)
    pred.reverse.sample(
        pred.generator.encode(torch.zeros(1, pred.num_points, 3)),
        4,
        on_step=lambda t, s: steps.append(t),
        steps=max(1, T // 2),
    )
    assert steps == list(range(max(1, T // 2) - 1, -1, -1))


def test_bench_infer_runs_without_checkpoints(tmp_path):
    """`make bench-infer` on a fresh clone (no trained checkpoints) times randomly initialised
    networks of the params' size: the untrained predictor must be a working GraspPredictor."""
    from pathlib import Path

    from experiments.infer import predictor, test_cloud

    params = Path(__file__).resolve().parents[1] / "params.yaml"
    pred, weights = predictor(params, tmp_path / "none", tmp_path / "none", "cpu")
    assert weights == "untrained (random init)"
    out = pred.predict(test_cloud(2048), n_samples=4, seed=0)
    assert out.poses.shape == (4, 4, 4) and out.scores.shape == (4,)


def test_a_six_d_generator_is_scored_on_the_discriminators_state(tmp_path):
    """A 6-D generator samples 9-number states; the discriminator still reads [kappa t, omega/pi]
    of the resulting poses."""
    disc = save_small_networks(tmp_path, rotation="6d")
    pred = GraspPredictor.load(tmp_path / "gen", tmp_path / "disc")
    assert pred.generator.cfg.rotation == "6d"
    pts = np.random.default_rng(0).uniform(-0.05, 0.05, (2000, 3)).astype(np.float32)
    out = pred.predict(pts, n_samples=16, remove_outliers=False)
    R = out.poses[:, :3, :3]
    assert np.allclose(np.swapaxes(R, 1, 2) @ R, np.eye(3), atol=1e-6)
    cloud = cloud_example(resample(pts, 256, np.random.default_rng(0)), 4.0)
    x = torch.from_numpy(poses_to_state(cloud.to_cloud[None] @ out.poses, 4.0))
    with torch.no_grad():
        want = disc.score(torch.from_numpy(cloud.points)[None], x).numpy()
    np.testing.assert_allclose(out.scores, want, atol=1e-5)
