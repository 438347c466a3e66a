"""The local geometry (model.local_geometry): the points around a grasp's TCP in its own frame,
and the discriminator and generator that read them."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest
import torch

from opengraspgen import se3
from opengraspgen.config import load_section, to_dict
from opengraspgen.learning.train_generator import TrainGeneratorParams
from opengraspgen.model.discriminator import load_discriminator
from opengraspgen.model.generator import GraspGenerator
from opengraspgen.model.local_geometry import (
    LocalGeometry,
    rotation_from_6d,
    rotation_from_state,
    thin,
)
from opengraspgen.model.state import poses_to_state, six_d_to_rotation
from tests.helpers import ROOT, SMALL_LOCAL, save_small_networks, small_generator_config

KAPPA = SMALL_LOCAL.kappa


def _grasps(n: int, rng) -> np.ndarray:
    """n random poses whose TCP lies near the origin (where the test clouds are)."""
    R = se3.random_rotations(n, rng)
    tcp = np.asarray(SMALL_LOCAL.tcp)
    return se3.make_pose(R, rng.normal(0, 0.02, (n, 3)) - R @ tcp)


def test_rotation_from_state_is_rodrigues():
    rng = np.random.default_rng(0)
    w = se3.so3_log(se3.random_rotations(64, rng))
    got = rotation_from_state(torch.from_numpy(w / np.pi))
    assert np.allclose(got.numpy(), se3.so3_exp(w), atol=1e-9)
    assert np.allclose(rotation_from_state(torch.zeros(1, 3)).numpy(), np.eye(3))


def test_rotation_from_6d_is_the_states_gram_schmidt():
    r = np.random.default_rng(0).normal(size=(64, 6))
    got = rotation_from_6d(torch.from_numpy(r)).numpy()
    assert np.allclose(got, six_d_to_rotation(r), atol=1e-9)


def test_a_generator_reading_local_geometry_learns_through_it():
    """The generator's loss reaches the local block's weights, and the block sees the noisy
    grasp: the same grasps near another surface get another noise prediction."""
    torch.manual_seed(0)
    g = GraspGenerator(small_generator_config(rotation="6d", local=to_dict(SMALL_LOCAL)))
    pts = torch.randn(2, 256, 3) * 0.1
    index = torch.tensor([0, 0, 1, 1])
    x0, noise = torch.randn(4, 9) * 0.1, torch.randn(4, 9)
    g.loss(pts, index, x0, torch.tensor([0, 3, 5, 9]), noise).backward()
    assert all(p.grad is not None and p.grad.abs().sum() > 0 for p in g.local.parameters())
    with torch.no_grad():
        ctx = g.encode(pts)
        given = g.encode(pts, g.encoder(pts))  # the encoder's output handed over
        assert torch.equal(given.emb, ctx.emb) and torch.equal(given.near, ctx.near)
        moved = type(ctx)(ctx.emb, ctx.near + 0.05)  # same object embedding, shifted surface
        t = torch.zeros(4, dtype=torch.long)
        assert (g.eps(ctx, index, x0, t) - g.eps(moved, index, x0, t)).abs().max() > 1e-4


def test_train_generator_takes_local_geometry_from_its_own_key():
    p = load_section(ROOT / "params.yaml", "train_generator", TrainGeneratorParams)
    on = dataclasses.replace(p.local_geometry, points=32)
    cfg = dataclasses.replace(p, local_geometry=on).network((0.0, 0.0, 0.1), 4.0)
    assert cfg.local.points == 32 and cfg.local.tcp == (0.0, 0.0, 0.1) and cfg.local.kappa == 4.0
    assert (
        dataclasses.replace(p, local_geometry=dataclasses.replace(on, points=0))
        .network((0.0, 0.0, 0.1), 4.0)
        .local
        is None
    )
    with pytest.raises(ValueError, match="set local_geometry instead"):
        dataclasses.replace(p, model=cfg).validate()


def test_the_feature_moves_with_the_grasp_not_the_frame():
    """Moving cloud and grasps together by a rigid motion leaves the feature unchanged; moving
    the grasps alone does not."""
    rng = np.random.default_rng(1)
    torch.manual_seed(0)
    net = LocalGeometry(SMALL_LOCAL, 8)
    cloud = rng.normal(0, 0.03, (128, 3))
    poses = _grasps(40, rng)
    T = se3.make_pose(se3.random_rotations(1, rng)[0], rng.normal(0, 0.1, 3))

    def feature(c, p):
        x = torch.from_numpy(poses_to_state(p, KAPPA))
        return net(torch.from_numpy((c * KAPPA).astype(np.float32))[None].expand(40, -1, -1), x)

    with torch.no_grad():
        base = feature(cloud, poses)
        moved = feature(cloud @ T[:3, :3].T + T[:3, 3], T[None] @ poses)
        shifted = poses.copy()
        shifted[:, :3, 3] += 0.02
        other = feature(cloud, shifted)
    assert torch.allclose(base, moved, atol=1e-4), (base - moved).abs().max()
    assert (base - other).abs().max() > 1e-2


def test_only_the_points_near_the_tcp_count():
    rng = np.random.default_rng(2)
    torch.manual_seed(0)
    net = LocalGeometry(SMALL_LOCAL, 8)
    pose = _grasps(1, rng)
    tcp = (pose[0] @ np.r_[SMALL_LOCAL.tcp, 1.0])[:3]
    near = tcp + rng.normal(0, 0.01, (SMALL_LOCAL.points, 3))
    far = tcp + 0.5 + rng.normal(0, 0.01, (64, 3))
    x = torch.from_numpy(poses_to_state(pose, KAPPA))

    def feature(c):
        return net(torch.from_numpy((c * KAPPA).astype(np.float32))[None], x)

    with torch.no_grad():
        base = feature(np.r_[near, far])
        far_moved = feature(np.r_[near, far + 0.3])
        near_moved = feature(np.r_[near + [0.01, 0, 0], far])
    assert torch.equal(base, far_moved)
    assert (base - near_moved).abs().max() > 1e-3


def test_the_feature_has_a_gradient_in_the_grasp():
    torch.manual_seed(0)
    net = LocalGeometry(SMALL_LOCAL, 8)
    x = torch.from_numpy(poses_to_state(_grasps(5, np.random.default_rng(3)), KAPPA))
    x.requires_grad_(True)
    net(torch.randn(5, 128, 3) * 0.1, x).sum().backward()
    assert torch.isfinite(x.grad).all() and x.grad.abs().sum() > 0


def test_thin_keeps_every_nth_point():
    pts = torch.arange(2048 * 3, dtype=torch.float32).view(1, 2048, 3)
    assert thin(pts, 512).shape == (1, 512, 3)
    assert torch.equal(thin(pts, 512)[0, 1], pts[0, 4])
    assert thin(pts, 4096).shape == (1, 2048, 3)  # fewer points than asked: all of them


def test_a_checkpoint_keeps_its_local_geometry_and_an_old_one_loads_without(tmp_path):
    disc = save_small_networks(tmp_path / "new")
    loaded, _ = load_discriminator(tmp_path / "new" / "disc")
    assert loaded.cfg.local == SMALL_LOCAL
    pts = torch.randn(1, 256, 3)
    x = torch.randn(30, 6)
    assert torch.equal(disc.score(pts, x), loaded.score(pts, x))
    # a config.json written before the local geometry existed: no `local` key
    save_small_networks(tmp_path / "old", local=False)
    cfg_file = tmp_path / "old" / "disc" / "config.json"
    cfg = json.loads(cfg_file.read_text())
    cfg["model"].pop("local", None)
    cfg_file.write_text(json.dumps(cfg))
    old, _ = load_discriminator(tmp_path / "old" / "disc")
    assert old.local is None and old.fuse.in_features == 2 * old.cfg.hidden


def test_a_bad_local_config_is_refused():
    from dataclasses import replace

    for bad in (
        {"points": 0},
        {"cloud_points": 0},
        {"scale": 0.0},
        {"widths": ()},
        {"kappa": -1.0},
    ):
        with pytest.raises(ValueError, match="local geometry"):
            replace(SMALL_LOCAL, **bad).validate()


def test_the_discriminator_is_trained_for_the_generator_s_gripper(tmp_path):
    """Its local geometry is centred on the gripper's TCP: a params gripper other than the one
    the generator was trained for is refused, naming both, before any data is read."""
    from opengraspgen.config import load_section
    from opengraspgen.grippers import load_description
    from opengraspgen.learning.train_discriminator import (
        TrainDiscriminatorParams,
        train_discriminator,
    )
    from opengraspgen.pointcloud import CloudParams
    from tests.helpers import ROOT

    save_small_networks(tmp_path)
    params = ROOT / "params.yaml"
    with pytest.raises(ValueError, match="'franka_panda'.*'robotiq_2f_140'"):
        train_discriminator(
            variant="offline",
            objects_dir=tmp_path / "missing",
            offline_dir=tmp_path / "missing",
            on_generator_dir=None,
            generator_dir=tmp_path / "gen",
            clouds=load_section(params, "clouds", CloudParams),
            gripper=load_description("robotiq_2f_140"),
            p=load_section(params, "train_discriminator", TrainDiscriminatorParams),
            out_dir=tmp_path / "out",
            plots_dir=tmp_path / "plots",
            progress=False,
        )
