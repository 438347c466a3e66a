"""Inference's form of the networks (deploy.reverse) gives the training form's grasps and scores."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from opengraspgen.deploy.predictor import GraspPredictor
from opengraspgen.deploy.reverse import ReverseLoop, Scorer, resample
from tests.helpers import save_small_networks


@pytest.fixture(scope="module")
def pred(tmp_path_factory):
    d = tmp_path_factory.mktemp("nets")
    save_small_networks(d, rotation="6d")
    p = GraspPredictor.load(d / "gen", d / "disc")
    torch.manual_seed(3)
    with torch.no_grad():  # weights away from their init, so every term matters
        for w in [*p.generator.parameters(), *p.disc.parameters()]:
            w.add_(0.05 * torch.randn_like(w))
    p.reverse, p.scorer = ReverseLoop(p.generator), Scorer(p.disc)  # from the weights as now
    return p


@pytest.fixture(scope="module")
def models(pred):
    return pred.generator, pred.disc


@pytest.mark.parametrize("noise_scale", [1.0, 0.5, 0.0])
def test_the_reverse_loop_draws_the_grasps_the_generator_draws(models, noise_scale):
    g, _ = models
    cloud = torch.randn(1, 256, 3)
    with torch.no_grad():
        obj = g.encode(cloud)
        want = g.sample(
            obj, torch.zeros(300, dtype=torch.long), torch.Generator().manual_seed(7), noise_scale
        )
        steps = []
        got = ReverseLoop(g).sample(
            obj, 300, torch.Generator().manual_seed(7), noise_scale, lambda t, s: steps.append(t)
        )
    assert steps == list(reversed(range(g.num_steps)))
    assert torch.allclose(got, want, atol=1e-4, rtol=0), (got - want).abs().max()


def test_resample_copies_kept_rows_over_dropped_ones():
    x = torch.arange(12.0).reshape(6, 2)
    e = -x
    keep = torch.tensor([True, False, True, False, False, True])
    x2, e2 = resample(x, e, keep, torch.Generator().manual_seed(0))
    assert torch.equal(x2[keep], x[keep])
    assert {tuple(r) for r in x2.tolist()} <= {tuple(r) for r in x[keep].tolist()}
    assert torch.equal(e2, -x2)  # each copy keeps its own noise prediction
    assert torch.equal(x, torch.arange(12.0).reshape(6, 2))  # the inputs are not written to
    for k in (None, torch.ones(6, dtype=torch.bool), torch.zeros(6, dtype=torch.bool)):
        assert resample(x, e, k, None)[0] is x  # nothing dropped, or nothing to copy from


def test_a_guide_steers_the_samples_and_a_silent_one_changes_nothing(models):
    g, _ = models
    loop = ReverseLoop(g)
    with torch.no_grad():
        obj = g.encode(torch.randn(1, 256, 3))
    draw = lambda guide=None: loop.sample(
        obj, 400, torch.Generator().manual_seed(7), 1.0, None, guide
    )
    base = draw()
    assert torch.equal(draw(lambda t, x0: None), base)  # the same random draws
    seen = []

    def up(t, x0):  # keep the grasps whose predicted end state has a positive first coordinate
        seen.append(t)
        return x0[:, 0] > 0 if t <= 3 else None

    guided = draw(up)
    assert seen == list(reversed(range(g.num_steps)))
    share = lambda x: (x[:, 0] > 0).float().mean().item()
    assert share(guided) > share(base) + 0.2, (share(guided), share(base))


def test_a_generator_reading_local_geometry_samples_alike_in_both_forms(tmp_path):
    save_small_networks(tmp_path, rotation="6d", generator_local=True)
    p = GraspPredictor.load(tmp_path / "gen", tmp_path / "disc")
    g = p.generator
    assert g.local is not None and g.fuse.in_features == 4 * g.cfg.hidden
    torch.manual_seed(5)
    with torch.no_grad():  # weights away from their init, so every term matters
        for w in g.parameters():
            w.add_(0.05 * torch.randn_like(w))
        obj = g.encode(torch.randn(1, 256, 3) * 0.1)
        assert obj.near is not None and obj.near.shape[1] <= g.cfg.local.cloud_points
        want = g.sample(obj, torch.zeros(300, dtype=torch.long), torch.Generator().manual_seed(7))
        got = ReverseLoop(g).sample(obj, 300, torch.Generator().manual_seed(7))
    assert torch.allclose(got, want, atol=1e-4, rtol=0), (got - want).abs().max()
    p.reverse = ReverseLoop(g)
    pts = np.random.default_rng(0).normal(0, 0.02, (800, 3))
    assert len(p.predict(pts, n_samples=40).poses) == 40  # the whole predict path


@pytest.mark.parametrize("local", [True, False])
def test_the_scorer_gives_the_discriminator_logits(tmp_path, local):
    d = save_small_networks(tmp_path, local=local)
    assert (d.local is not None) == local
    torch.manual_seed(4)
    with torch.no_grad():  # weights away from their init, so every term matters
        for w in d.parameters():
            w.add_(0.05 * torch.randn_like(w))
    cloud = torch.randn(1, 256, 3)
    x = torch.randn(500, 6)
    with torch.no_grad():
        ctx = d.context(cloud)
        want = d.logits(ctx, torch.zeros(500, dtype=torch.long), x)
        got = Scorer(d).logits(ctx, x)
    assert torch.allclose(got, want, atol=1e-4, rtol=0), (got - want).abs().max()


def test_predict_reports_its_phases(pred):
    g = pred.generator
    pts = np.random.default_rng(0).normal(0, 0.01, (800, 3))
    timings: dict = {}
    out = pred.predict(pts, n_samples=50, remove_outliers=True, timings=timings)
    assert len(out.poses) == 50
    assert len(timings["reverse_steps"]) == g.num_steps
    for phase in ("prepare", "encoder", "reverse_loop", "align_refine", "scoring", "filters"):
        assert timings[phase] >= 0, phase
    assert sum(timings["reverse_steps"]) <= timings["reverse_loop"] + 1e-6
    again = pred.predict(pts, n_samples=50, remove_outliers=True)  # no timings: the same grasps
    assert np.array_equal(again.poses, out.poses)


def test_bench_infer_times_both_forms(pred):
    """`make bench-infer`'s interleaved timing runs the inference form and the training form
    through predict (it broke when ReverseLoop.sample gained its guide)."""
    from experiments.infer import interleaved

    pts = np.random.default_rng(0).normal(0, 0.02, (300, 3))
    out = interleaved(pred, pts, grasps=8, repeats=1)
    assert set(out) == {"infer_interleaved_ms_median", "infer_training_form_ms_median"}
    assert all(v > 0 for v in out.values())
