"""The training utilities (opengraspgen.learning.training): the weights' EMA and the loss's precision."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from opengraspgen.learning.training import EMA, autocast

from .test_generator import _poses, small_config


def test_ema_follows_the_warmed_up_decay():
    torch.manual_seed(0)
    model = torch.nn.Linear(3, 2)
    ema = EMA(model, 0.9)
    start = ema.model.weight.clone()
    assert torch.equal(start, model.weight) and not ema.model.weight.requires_grad
    with torch.no_grad():
        model.weight.fill_(1.0)
    ema.update(model, 0)  # weight 1 - min(0.9, 1/10) = 0.9 on the trained weights
    assert torch.allclose(ema.model.weight, 0.1 * start + 0.9)
    for step in range(1, 200):
        ema.update(model, step)
    assert torch.allclose(ema.model.weight, torch.ones_like(start), atol=1e-6)
    assert not torch.equal(model.weight, start), "the trained model itself is not touched"


def test_ema_averages_away_noise_in_the_trained_weights():
    """An EMA of weights jittering around a value is closer to it than the last weights are."""
    model = torch.nn.Linear(50, 50, bias=False)
    ema = EMA(model, 0.99)
    rng = np.random.default_rng(0)
    for step in range(2000):
        with torch.no_grad():
            model.weight.copy_(torch.from_numpy(rng.normal(1.0, 0.1, (50, 50))).float())
        ema.update(model, step)
    last = model.weight.detach()
    assert float((ema.model.weight - 1).abs().mean()) < 0.2 * float((last - 1).abs().mean())


@pytest.mark.parametrize("decay", [0.0, 1.0, -0.5])
def test_ema_rejects_a_decay_outside_the_open_interval(decay):
    with pytest.raises(ValueError, match="decay"):
        EMA(torch.nn.Linear(2, 2), decay)


def test_bf16_autocast_computes_in_bf16_and_keeps_float32_weights_and_gradients():
    cpu = torch.device("cpu")
    torch.manual_seed(0)
    from opengraspgen.model.generator import GraspGenerator
    from opengraspgen.model.state import poses_to_state

    model = GraspGenerator(small_config(32))
    lin = torch.nn.Linear(4, 4)
    with autocast(cpu, "bf16"):
        assert lin(torch.ones(1, 4)).dtype == torch.bfloat16
    with autocast(cpu, "float32"):
        assert lin(torch.ones(1, 4)).dtype == torch.float32
    g = torch.Generator().manual_seed(0)
    args = (
        torch.randn(1, 256, 3, generator=g),
        torch.zeros(8, dtype=torch.long),
        torch.from_numpy(poses_to_state(_poses(8), 4.0, model.cfg.rotation)),
        torch.randint(0, 10, (8,), generator=g),
        torch.randn(8, model.cfg.state_dim, generator=g),
    )
    full = model(*args)
    with autocast(cpu, "bf16"):
        half = model(*args).float()
    half.backward()
    assert all(p.dtype == torch.float32 for p in model.parameters())
    assert model.head[-1].weight.grad.dtype == torch.float32
    h, f = float(half.detach()), float(full.detach())
    assert np.isfinite(h) and abs(h - f) < 0.05 * f
    assert h != f, "bf16 did change the arithmetic"
