"""The generator and discriminator networks: state maps, checkpoints, an overfit test and a
directional discriminator test (issue 3 item 10)."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest
import torch
import trimesh

from opengraspgen import se3
from opengraspgen.config import from_dict, load_section, to_dict
from opengraspgen.learning.train_generator import TrainGeneratorParams
from opengraspgen.learning.views import complete_view, make_example
from opengraspgen.metrics import coverage_matrix
from opengraspgen.model.checkpoint import (
    CheckpointError,
    CheckpointInfo,
    load_generator,
    save_checkpoint,
)
from opengraspgen.model.discriminator import (
    DiscriminatorConfig,
    GraspDiscriminator,
    load_discriminator,
)
from opengraspgen.model.encoders import EncoderConfig
from opengraspgen.model.generator import GeneratorConfig, GraspGenerator
from opengraspgen.model.local_geometry import Context
from opengraspgen.model.state import poses_to_state, six_d_to_rotation, state_dim, state_to_poses
from opengraspgen.pointcloud import DEFAULT_CLOUD_PARAMS
from tests.helpers import SCHED, SMALL_ENCODER


def small_config(hidden: int = 128) -> GeneratorConfig:
    raw = {
        "encoder": SMALL_ENCODER,
        "hidden": hidden,
        "n_res_blocks": 2,
        "time_embed_dim": 32,
        "fourier_bands": 6,
        "translation_schedule": SCHED,
        "rotation_schedule": SCHED,
    }
    return from_dict(GeneratorConfig, raw, "test")


@pytest.mark.parametrize("rotation", ["axis_angle", "6d"])
def test_state_round_trip(rotation):
    rng = np.random.default_rng(0)
    R = se3.random_rotations(50, rng)
    poses = se3.make_pose(R, rng.uniform(-0.2, 0.2, (50, 3)))
    x = poses_to_state(poses, kappa=3.3, rotation=rotation)
    assert x.shape == (50, state_dim(rotation)) and x.dtype == np.float32
    if rotation == "axis_angle":
        assert np.all(np.linalg.norm(x[:, 3:], axis=1) <= 1 + 1e-6)  # omega / pi in the unit ball
    else:  # closing and approach axes, unit vectors
        assert np.allclose(np.linalg.norm(x[:, 3:].reshape(-1, 2, 3), axis=2), 1, atol=1e-6)
    back = state_to_poses(x, 3.3, rotation)
    assert np.allclose(back[:, :3, 3], poses[:, :3, 3], atol=1e-6)
    assert np.all(se3.rotation_angle(np.swapaxes(back[:, :3, :3], 1, 2) @ poses[:, :3, :3]) < 1e-5)


def test_six_d_states_are_continuous_across_the_axis_angle_cut():
    """Two rotations 2 degrees apart on either side of |omega| = pi: the axis-angle states lie on
    opposite sides of the ball, the 6-D states next to each other."""
    axis = np.array([0.3, -0.5, 0.8]) / np.linalg.norm([0.3, -0.5, 0.8])
    R = se3.so3_exp(np.stack([(math.pi - 0.0175) * axis, (math.pi + 0.0175) * axis]))
    poses = se3.make_pose(R, np.zeros((2, 3)))
    assert se3.rotation_angle(R[0].T @ R[1]) < 0.04
    aa = poses_to_state(poses, 1.0, "axis_angle")
    six = poses_to_state(poses, 1.0, "6d")
    assert np.linalg.norm(aa[0] - aa[1]) > 1.9
    assert np.linalg.norm(six[0] - six[1]) < 0.06


def test_six_d_maps_any_six_numbers_to_a_rotation_keeping_the_approach():
    r = np.random.default_rng(0).normal(size=(200, 6))
    r[0] = [0, 0, 1, 0, 0, 2]  # closing parallel to approach: still a rotation
    R = six_d_to_rotation(r)
    assert np.allclose(np.swapaxes(R, 1, 2) @ R, np.eye(3), atol=1e-9)
    assert np.allclose(np.linalg.det(R), 1.0)
    a = r[:, 3:] / np.linalg.norm(r[:, 3:], axis=1, keepdims=True)
    assert np.allclose(R[:, :, 2], a)  # the approach axis is kept exactly
    c = r[1:, :3] / np.linalg.norm(r[1:, :3], axis=1, keepdims=True)
    assert np.all(np.sum(R[1:, :, 0] * c, axis=1) > 0)  # the closing axis keeps its side


def test_six_d_generator_trains_and_samples_rotations():
    cfg = dataclasses.replace(small_config(32), rotation="6d")
    torch.manual_seed(0)
    model = GraspGenerator(cfg)
    g = torch.Generator().manual_seed(0)
    x0 = torch.from_numpy(poses_to_state(_poses(8), 4.0, "6d"))
    pts = torch.randn(1, 256, 3, generator=g)
    loss = model(
        pts,
        torch.zeros(8, dtype=torch.long),
        x0,
        torch.randint(0, 10, (8,), generator=g),
        torch.randn(8, 9, generator=g),
    )
    loss.backward()
    assert torch.isfinite(loss) and model.head[-1].weight.grad.shape[0] == 9
    x = model.sample(model.encode(pts), torch.zeros(5, dtype=torch.long), g)
    assert x.shape == (5, 9)
    R = state_to_poses(x, 4.0, "6d")[:, :3, :3]
    assert np.allclose(np.swapaxes(R, 1, 2) @ R, np.eye(3), atol=1e-6)
    with pytest.raises(ValueError, match="6d states have 9 numbers"):
        state_to_poses(x[:, :6], 4.0, "6d")


def test_a_config_without_rotation_is_the_axis_angle_generator():
    """Checkpoints written before the 6-D option have no `rotation` key: they load as axis-angle."""
    raw = to_dict(small_config(32))
    del raw["rotation"]
    assert from_dict(GeneratorConfig, raw, "old").rotation == "axis_angle"


def _poses(n: int) -> np.ndarray:
    rng = np.random.default_rng(1)
    return se3.make_pose(se3.random_rotations(n, rng), rng.uniform(-0.05, 0.05, (n, 3)))


def test_checkpoint_round_trip_weights_only(tmp_path):
    torch.manual_seed(0)
    model = GraspGenerator(small_config())
    info = CheckpointInfo(kappa=3.0, num_points=256, gripper="franka_panda", val_objects=("a", "b"))
    save_checkpoint(tmp_path / "g", "generator", model, model.cfg, info)
    loaded, got = load_generator(tmp_path / "g")
    assert got == info and loaded.cfg.hidden == 128
    for (k, a), (_, b) in zip(model.state_dict().items(), loaded.state_dict().items()):
        assert torch.equal(a, b), k
    save_checkpoint(tmp_path / "g2", "generator", model, model.cfg, info)
    assert (tmp_path / "g" / "weights.pt").read_bytes() == (
        tmp_path / "g2" / "weights.pt"
    ).read_bytes()
    with pytest.raises(CheckpointError, match="kind"):
        load_discriminator(tmp_path / "g")
    with pytest.raises(CheckpointError, match="not a checkpoint"):
        load_generator(tmp_path / "missing")


def box_setup(n_pos: int = 6):
    """A 6 x 4 x 20 cm box and side grasps (approach along -x, fingers across the 4 cm) at three
    heights and two rolls, mesh frame. (Top-down grasps would all have rotation angle pi, the
    log map's cut, a needlessly hard case for a 10-step test.)"""
    mesh = trimesh.creation.box((0.06, 0.04, 0.2))
    poses = []
    for k in range(n_pos):
        R = se3.rotation_from_z(np.array([-1.0, 0, 0]), np.array([0, 1.0, 0]))
        R = R @ se3.so3_exp(np.array([0, 0, 0.4 * (k % 2)]))
        tcp = np.array([0.0, 0.0, -0.05 + 0.05 * (k // 2)])
        poses.append(se3.make_pose(R, tcp - 0.1034 * R[:, 2]))
    return mesh, np.stack(poses)


# Golden output of GraspGenerator.sample with the network replaced by eps(x, t) = 0.1 x + 0.01 t,
# the model config of params.yaml (train_generator.model: log_snr_linear translation and rotation
# schedules, T = 10), 4 grasps, torch.Generator().manual_seed(0), float32, CPU (torch 2.13 CPU,
# Linux x86-64). Produced once by running exactly this test's setup on generator.py, schedule.py
# and params.yaml as of commit 98ca508 and printing x.tolist(); values at +-1 come from the x0
# clipping. A change to the schedules in params.yaml, to the reverse step, to the order of the
# loop's draws or to the clipping changes them: recompute them on purpose, never to make it pass.
GOLDEN_SAMPLE = [
    [
        0.7247303128242493,
        0.9897017478942871,
        0.7839444279670715,
        -0.9866166710853577,
        0.8278626203536987,
        -0.995529294013977,
    ],
    [
        -0.9962615370750427,
        -0.6955182552337646,
        1.0001051425933838,
        0.4379279315471649,
        -1.0001051425933838,
        0.7607863545417786,
    ],
    [
        0.9967260956764221,
        -0.7226935029029846,
        0.8732903599739075,
        0.25475749373435974,
        -0.2952280342578888,
        -0.9794115424156189,
    ],
    [
        0.6568374037742615,
        -0.6942270994186401,
        -0.3510100841522217,
        0.2820872664451599,
        -0.9460495710372925,
        0.6990790367126465,
    ],
]


def test_sample_loop_golden_with_a_fixed_noise_model():
    """The real reverse loop (GraspGenerator.sample) end to end, diffusers-style: a fixed dummy
    noise model in place of the network, pinned final sample (of the axis-angle state; the
    schedules are params.yaml's kinds at T = 10)."""
    params = Path(__file__).resolve().parents[1] / "params.yaml"
    cfg = load_section(params, "train_generator", TrainGeneratorParams).model
    ten = lambda s: dataclasses.replace(s, num_steps=10)
    cfg = dataclasses.replace(
        cfg,
        rotation="axis_angle",
        translation_schedule=ten(cfg.translation_schedule),
        rotation_schedule=ten(cfg.rotation_schedule),
    )
    model = GraspGenerator(cfg)
    seen = []

    def eps(obj, index, x, t):
        assert x.shape == (4, 6) and t.shape == (4,) and (t == t[0]).all()
        seen.append(int(t[0]))
        return 0.1 * x + 0.01 * t[:, None].to(x.dtype)

    model.eps = eps  # the instance attribute shadows the method sample() calls
    x = model.sample(
        Context(torch.zeros(1, cfg.hidden), None),
        torch.zeros(4, dtype=torch.long),
        torch.Generator().manual_seed(0),
    )
    assert model.num_steps == 10 and seen == list(range(9, -1, -1))
    assert x.dtype == torch.float32 and x.shape == (4, 6)
    torch.testing.assert_close(x, torch.tensor(GOLDEN_SAMPLE), rtol=0, atol=1e-5)


def test_sample_noise_scale_one_is_the_trained_sampler_and_lower_is_colder():
    """noise_scale=1 reproduces the default sampler bit for bit; a lower scale spreads the
    samples less (same x_T and draws); a scale outside [0, 1] is refused."""
    params = Path(__file__).resolve().parents[1] / "params.yaml"
    cfg = load_section(params, "train_generator", TrainGeneratorParams).model
    model = GraspGenerator(cfg).eval()
    model.eps = lambda obj, index, x, t: 0.5 * x  # a noise model pulling every sample to 0
    obj, index = Context(torch.zeros(1, cfg.hidden), None), torch.zeros(2000, dtype=torch.long)
    draw = lambda **kw: model.sample(obj, index, torch.Generator().manual_seed(0), **kw)
    default, one, half, zero = (
        draw(),
        draw(noise_scale=1.0),
        draw(noise_scale=0.5),
        draw(noise_scale=0.0),
    )
    torch.testing.assert_close(one, default, rtol=0, atol=0)
    spread = [x.std(0).mean().item() for x in (one, half, zero)]
    assert spread[0] > spread[1] > spread[2]
    with pytest.raises(ValueError, match="noise_scale"):
        draw(noise_scale=1.5)


def test_sample_in_fewer_steps_visits_the_respaced_timesteps():
    """steps=T is the default loop bit for bit; steps < T calls the network at the respaced
    timesteps, last to first, and the denoising score averages over the same ones."""
    params = Path(__file__).resolve().parents[1] / "params.yaml"
    cfg = load_section(params, "train_generator", TrainGeneratorParams).model
    ten = lambda s: dataclasses.replace(s, num_steps=10)
    cfg = dataclasses.replace(
        cfg,
        translation_schedule=ten(cfg.translation_schedule),
        rotation_schedule=ten(cfg.rotation_schedule),
    )
    model = GraspGenerator(cfg).eval()
    seen = []

    def eps(obj, index, x, t):
        seen.append(int(t[0]))
        return 0.5 * x

    model.eps = eps
    obj, index = Context(torch.zeros(1, cfg.hidden), None), torch.zeros(8, dtype=torch.long)
    draw = lambda **kw: model.sample(obj, index, torch.Generator().manual_seed(0), **kw)
    torch.testing.assert_close(draw(steps=10), draw(), rtol=0, atol=0)
    seen.clear()
    draw(steps=4)
    assert seen == [9, 6, 3, 0]
    seen.clear()
    model.denoising_score(obj, index, torch.zeros(8, cfg.state_dim), draws=1, steps=4)
    assert seen == [0, 3, 6, 9]
    with pytest.raises(ValueError, match="steps must be in"):
        draw(steps=11)


@pytest.mark.slow
@pytest.mark.parametrize("rotation", ["axis_angle", "6d"])
def test_overfit_one_box(rotation):
    """Trained on one box, most samples land within 1 cm / 0.2 rad of a positive."""
    torch.manual_seed(0)
    mesh, pos = box_setup()
    kappa = 4.0
    params = DEFAULT_CLOUD_PARAMS
    view = complete_view(mesh, params, np.random.default_rng(0))
    ex = make_example(
        view, params, kappa, np.random.default_rng(1), pos, augment=False, rotation=rotation
    )
    pts = torch.from_numpy(ex.points)[None]
    x0 = torch.from_numpy(ex.states)
    model = GraspGenerator(dataclasses.replace(small_config(256), rotation=rotation))
    opt = torch.optim.AdamW(model.parameters(), lr=2e-3)
    g = torch.Generator().manual_seed(0)
    n = 256
    for _ in range(600):
        idx = torch.randint(0, len(pos), (n,), generator=g)
        t = torch.randint(0, 10, (n,), generator=g)
        noise = torch.randn((n, state_dim(rotation)), generator=g)
        loss = model(pts, torch.zeros(n, dtype=torch.long), x0[idx], t, noise)
        opt.zero_grad()
        loss.backward()
        opt.step()
    model.eval()
    obj = model.encode(pts)
    x = model.sample(obj, torch.zeros(200, dtype=torch.long), torch.Generator().manual_seed(1))
    samples = np.linalg.inv(ex.to_cloud)[None] @ state_to_poses(x, kappa, rotation)
    near = coverage_matrix(samples, pos, trans_radius=0.01, rot_radius=0.2, symmetric=False).any(1)
    assert near.mean() > 0.7, f"only {near.mean():.2f} of samples near a positive"
    # the generator's own score prefers the training positives over random poses
    far = se3.make_pose(
        se3.random_rotations(len(pos), np.random.default_rng(2)), np.full((len(pos), 3), 0.05)
    )
    s_pos = model.denoising_score(
        obj, torch.zeros(len(pos), dtype=torch.long), x0, 4, torch.Generator().manual_seed(3)
    )
    x_far = torch.from_numpy(poses_to_state(ex.to_cloud[None] @ far, kappa, rotation))
    s_far = model.denoising_score(
        obj, torch.zeros(len(pos), dtype=torch.long), x_far, 4, torch.Generator().manual_seed(3)
    )
    assert s_pos.mean() > s_far.mean()


def test_discriminator_penalises_a_grasp_pushed_into_the_object():
    """Positives at the right depth vs negatives pushed 1-4 cm into the box or pulled 3-8 cm out:
    afterwards a held-out positive pushed 2 cm in scores lower than the positive itself."""
    torch.manual_seed(0)
    rng = np.random.default_rng(0)
    mesh = trimesh.creation.box((0.06, 0.04, 0.2))
    kappa = 4.0
    params = DEFAULT_CLOUD_PARAMS
    view = complete_view(mesh, params, rng)
    ex = make_example(view, params, kappa, rng, augment=False)

    def top_down(n, shift):
        R = se3.so3_exp(np.array([math.pi, 0, 0]))[None] @ se3.so3_exp(
            np.stack([np.zeros(n), np.zeros(n), rng.uniform(-math.pi, math.pi, n)], 1)
        )
        t = np.stack(
            [rng.uniform(-0.01, 0.01, n), rng.uniform(-0.01, 0.01, n), 0.1 + 0.1034 - shift], 1
        )
        return se3.make_pose(R, t)

    pos = top_down(400, rng.uniform(0.0, 0.01, 400))
    neg = np.concatenate(
        [top_down(200, rng.uniform(0.01, 0.04, 200)), top_down(200, -rng.uniform(0.03, 0.08, 200))]
    )
    poses = np.concatenate([pos, neg])
    labels = torch.tensor([1.0] * len(pos) + [0.0] * len(neg))
    x = torch.from_numpy(poses_to_state(ex.to_cloud[None] @ poses, kappa))
    cfg = DiscriminatorConfig(
        encoder=from_dict(EncoderConfig, SMALL_ENCODER, "test"),
        hidden=128,
        n_res_blocks=2,
        fourier_bands=6,
    )
    disc = GraspDiscriminator(cfg)
    ctx = disc.context(torch.from_numpy(ex.points)[None])
    opt = torch.optim.AdamW([p for p in disc.parameters() if p.requires_grad], lr=2e-3)
    idx0 = torch.zeros(len(x), dtype=torch.long)
    for _ in range(400):
        loss = torch.nn.functional.binary_cross_entropy_with_logits(disc(ctx, idx0, x), labels)
        opt.zero_grad()
        loss.backward()
        opt.step()
    held = top_down(100, np.full(100, 0.005))
    pushed = held.copy()
    pushed[:, :3, 3] += 0.02 * held[:, :3, 2]  # 2 cm further along the approach axis
    pts = torch.from_numpy(ex.points)[None]
    s_held = disc.score(pts, torch.from_numpy(poses_to_state(ex.to_cloud[None] @ held, kappa)))
    s_push = disc.score(pts, torch.from_numpy(poses_to_state(ex.to_cloud[None] @ pushed, kappa)))
    assert (s_push < s_held).float().mean() > 0.9
    assert float(s_held.mean()) > 0.5 > float(s_push.mean())
    # the encoder stayed frozen
    assert not any(p.requires_grad for p in disc.encoder.parameters())
