"""DDPM schedules: golden values, config round trip, and the reverse loop with an oracle."""

import math
from pathlib import Path

import numpy as np
import pytest
import torch

from opengraspgen.config import load_section
from opengraspgen.learning.train_generator import TrainGeneratorParams
from opengraspgen.model.schedule import NoiseSchedule, ScheduleConfig

OFFICIAL = ScheduleConfig("scaled_linear", 10, 1e-4, 0.02, 0.008, 0.999)
COSINE = ScheduleConfig("cosine", 10, 1e-4, 0.02, 0.008, 0.999)
# the project's default (params.yaml train_generator.model.translation_schedule: log_snr_linear)
DEFAULT = load_section(
    Path(__file__).resolve().parents[1] / "params.yaml", "train_generator", TrainGeneratorParams
).model.translation_schedule


def test_official_translation_schedule_never_reaches_noise():
    s = NoiseSchedule(OFFICIAL)
    betas = np.linspace(0.01, math.sqrt(0.02), 10) ** 2
    assert s.alphas_cumprod[0].item() == pytest.approx(0.9999, abs=1e-12)
    assert s.alphas_cumprod[-1].item() == pytest.approx(np.prod(1 - betas), rel=1e-12)
    assert s.alphas_cumprod[-1].item() == pytest.approx(
        0.9274, abs=1e-4
    )  # docs/design.md §12: ~0.93


def test_cosine_schedule_golden_values_and_final_noise():
    s = NoiseSchedule(COSINE)
    f = lambda t: math.cos((t / 10 + 0.008) / 1.008 * math.pi / 2) ** 2
    assert s.alphas_cumprod[0].item() == pytest.approx(f(1) / f(0), rel=1e-12)
    assert s.alphas_cumprod[8].item() == pytest.approx(f(9) / f(0), rel=1e-12)
    # the last beta would be 1; capped at max_beta
    assert s.alphas_cumprod[9].item() == pytest.approx(0.001 * f(9) / f(0), rel=1e-9)
    assert s.alphas_cumprod[9].item() < 1e-4
    t = 1
    ab = s.alphas_cumprod
    expected = s.betas[t] * (1 - ab[t - 1]) / (1 - ab[t])
    assert s.posterior_variance[t].item() == pytest.approx(expected.item(), rel=1e-12)
    assert s.posterior_variance[0].item() == 0.0


def test_add_noise_at_t0_is_nearly_x0_and_config_round_trips():
    s = NoiseSchedule(OFFICIAL)
    x0 = torch.rand(64, 6) * 2 - 1
    xt = s.add_noise(
        x0,
        torch.randn(64, 6, generator=torch.Generator().manual_seed(0)),
        torch.zeros(64, dtype=torch.long),
    )
    assert torch.allclose(xt, x0, atol=0.05)
    back = NoiseSchedule.from_dict(s.to_dict())
    assert back.config == s.config and torch.equal(back.alphas_cumprod, s.alphas_cumprod)


@pytest.mark.parametrize("cfg", [OFFICIAL, COSINE])
def test_reverse_loop_with_an_oracle_recovers_x0(cfg):
    s = NoiseSchedule(cfg)
    g = torch.Generator().manual_seed(1)
    x0 = torch.rand(32, 6, generator=g) * 1.8 - 0.9  # inside the clipping range
    x = torch.randn(32, 6, generator=g, dtype=torch.float64)
    x0 = x0.to(torch.float64)
    for t in reversed(range(s.num_steps)):
        ab = s.alphas_cumprod[t]
        eps = (x - ab.sqrt() * x0) / (1 - ab).sqrt()  # the exact noise of x given x0
        x = s.step(eps, t, x, generator=g)
    assert torch.allclose(x, x0, atol=1e-9)


def closed_form_posterior(betas: np.ndarray, t: int) -> tuple[float, float, float]:
    """(coefficient of x0, coefficient of x_t, variance) of q(x_{t-1} | x_t, x0), Ho et al. 2020
    eq. 6-7, from the betas alone:
        mu = sqrt(abar_{t-1}) beta_t / (1 - abar_t) x0 + sqrt(alpha_t) (1 - abar_{t-1}) / (1 - abar_t) x_t
        var = beta_t (1 - abar_{t-1}) / (1 - abar_t)"""
    abar = np.cumprod(1.0 - betas)
    ab, ab_prev, beta = abar[t], (abar[t - 1] if t > 0 else 1.0), betas[t]
    c0 = math.sqrt(ab_prev) * beta / (1 - ab)
    ct = math.sqrt(1 - beta) * (1 - ab_prev) / (1 - ab)
    return c0, ct, beta * (1 - ab_prev) / (1 - ab)


def consistent_eps(s: NoiseSchedule, x_t: torch.Tensor, x0: torch.Tensor, t: int) -> torch.Tensor:
    ab = s.alphas_cumprod[t]
    return (x_t - ab.sqrt() * x0) / (1 - ab).sqrt()


@pytest.mark.parametrize("cfg", [DEFAULT, COSINE, OFFICIAL], ids=["default", "cosine", "official"])
@pytest.mark.parametrize("t", [1, 4, 9])
def test_reverse_step_is_the_closed_form_posterior_sample(cfg, t):
    """At t > 0 the step is mu + sqrt(var) z for the z it draws: replay the generator to get z
    and compare with the closed-form mean and variance (not the schedule's own tensors)."""
    s = NoiseSchedule(cfg)
    c0, ct, var = closed_form_posterior(s.betas.numpy(), t)
    g = torch.Generator().manual_seed(7)
    x0 = torch.rand(16, 3, generator=g, dtype=torch.float64) * 1.6 - 0.8  # inside the clip range
    x_t = torch.randn(16, 3, generator=g, dtype=torch.float64) * 1.5
    eps = consistent_eps(s, x_t, x0, t)
    state = g.get_state()
    out = s.step(eps, t, x_t, generator=g)
    z = torch.randn(x_t.shape, generator=torch.Generator().set_state(state), dtype=torch.float64)
    expected = c0 * x0 + ct * x_t + math.sqrt(var) * z
    assert var > 0
    torch.testing.assert_close(out, expected, rtol=1e-10, atol=1e-12)
    # the schedule's precomputed variance is the same closed form
    assert s.posterior_variance[t].item() == pytest.approx(var, rel=1e-12)


@pytest.mark.parametrize("scale", [0.0, 0.5])
def test_reverse_step_noise_scale_scales_only_the_fresh_noise(scale):
    """noise_scale s: the same posterior mean plus s times the same draw (s = 1 is the DDPM step,
    s = 0 the mean); the last step adds no noise at any scale."""
    s = NoiseSchedule(DEFAULT)
    g = torch.Generator().manual_seed(5)
    x0 = torch.rand(16, 3, generator=g, dtype=torch.float64) * 1.6 - 0.8
    x_t = torch.randn(16, 3, generator=g, dtype=torch.float64)
    for t in (0, 3, 9):
        eps = consistent_eps(s, x_t, x0, t)
        full = s.step(eps, t, x_t, torch.Generator().manual_seed(t))
        mean = s.step(eps, t, x_t, torch.Generator().manual_seed(t), noise_scale=0.0)
        out = s.step(eps, t, x_t, torch.Generator().manual_seed(t), noise_scale=scale)
        torch.testing.assert_close(out, mean + scale * (full - mean), rtol=1e-10, atol=1e-12)
        if t == 0:
            torch.testing.assert_close(full, mean, rtol=0, atol=0)
        else:
            assert (full - mean).abs().max() > 1e-3  # the draw is there to scale


@pytest.mark.parametrize("cfg", [DEFAULT, COSINE], ids=["default", "cosine"])
def test_reverse_step_empirical_mean_and_variance_at_t_gt_0(cfg):
    """Many draws of one step from one x_t (x0-consistent eps): the sample mean and variance
    match the closed form, whatever order the step draws its noise in."""
    s = NoiseSchedule(cfg)
    n = 200_000
    x0 = torch.tensor([0.5, -0.3, 0.1], dtype=torch.float64)
    x_t = torch.tensor([0.2, 1.1, -0.7], dtype=torch.float64)
    for t in (1, 5, 8):
        c0, ct, var = closed_form_posterior(s.betas.numpy(), t)
        xs, x0s = x_t.expand(n, 3).clone(), x0.expand(n, 3)
        g = torch.Generator().manual_seed(t)
        out = s.step(consistent_eps(s, xs, x0s, t), t, xs, generator=g)
        mean = (c0 * x0 + ct * x_t).numpy()
        se = math.sqrt(var / n)
        np.testing.assert_allclose(out.mean(0).numpy(), mean, atol=5 * se)
        np.testing.assert_allclose(out.var(0).numpy(), var, rtol=5 * math.sqrt(2 / n))


def test_reverse_step_at_t0_is_the_noiseless_mean():
    s = NoiseSchedule(DEFAULT)
    g = torch.Generator().manual_seed(3)
    x0 = torch.rand(8, 3, generator=g, dtype=torch.float64) * 1.6 - 0.8
    x_t = torch.randn(8, 3, generator=g, dtype=torch.float64)
    out = s.step(consistent_eps(s, x_t, x0, 0), 0, x_t, generator=g)
    c0, ct, var = closed_form_posterior(s.betas.numpy(), 0)
    assert var == 0.0 and ct == 0.0 and c0 == pytest.approx(1.0, rel=1e-12)
    torch.testing.assert_close(out, x0, rtol=0, atol=1e-12)


def test_x0_prediction_is_clipped_and_bad_config_rejected():
    s = NoiseSchedule(COSINE)
    x0 = s.predict_x0(torch.full((2, 6), 50.0), torch.zeros(2, 6), torch.tensor([3, 3]))
    assert x0.abs().max().item() == 1.0
    with pytest.raises(ValueError, match="beta_start < beta_end"):
        NoiseSchedule(ScheduleConfig("linear", 10, 0.02, 1e-4, 0.008, 0.999))


def test_log_snr_schedule_starts_near_x0_and_ends_at_noise():
    s = NoiseSchedule(ScheduleConfig("log_snr_linear", 10, 1e-4, 0.02, 0.008, 0.999, 9.0, -9.0))
    ab = s.alphas_cumprod
    assert abs(float(ab[0]) - 1 / (1 + math.exp(-9))) < 1e-12  # sigmoid(9)
    assert abs(float(ab[-1]) - 1 / (1 + math.exp(9))) < 1e-12  # sigmoid(-9) ~ 1.2e-4
    logsnr = torch.log(ab / (1 - ab))
    assert torch.allclose(logsnr, torch.linspace(9, -9, 10, dtype=torch.float64), atol=1e-9)
    assert torch.all(s.betas > 0) and torch.all(s.betas < 1)
    # far finer first step than cosine's (noise std 0.011 vs 0.17)
    cos = NoiseSchedule(COSINE)
    assert (1 - ab[0]).sqrt() < 0.1 * (1 - cos.alphas_cumprod[0]).sqrt()
    with pytest.raises(ValueError, match="logsnr_min < logsnr_max"):
        NoiseSchedule(ScheduleConfig("log_snr_linear", 10, 1e-4, 0.02, 0.008, 0.999, -1.0, 1.0))


LOG_SNR_50 = ScheduleConfig("log_snr_linear", 50)


def test_respaced_schedule_visits_the_trained_timesteps_with_their_noise_levels():
    """A T = 50 chain seen at 10 steps: the first and last timesteps kept, each step's alpha_bar
    the trained one at its timestep, and betas that multiply back to those alpha_bars."""
    s = NoiseSchedule(LOG_SNR_50)
    r = s.respaced(10)
    assert r.num_steps == 10 and s.num_steps == 50
    assert r.timesteps.tolist() == [0, 5, 11, 16, 22, 27, 33, 38, 44, 49]
    assert torch.allclose(r.alphas_cumprod, s.alphas_cumprod[r.timesteps], rtol=1e-12, atol=0)
    assert torch.allclose(torch.cumprod(1 - r.betas, 0), r.alphas_cumprod, rtol=1e-12)
    assert r.posterior_variance[0].item() == 0.0
    assert s.respaced(50) is s
    with pytest.raises(ValueError, match="steps must be in"):
        s.respaced(51)


def test_a_respaced_reverse_loop_with_an_oracle_recovers_x0():
    """The respaced chain is a DDPM of its own: with the exact noise it lands on x0."""
    s = NoiseSchedule(LOG_SNR_50).respaced(7)
    g = torch.Generator().manual_seed(2)
    x0 = (torch.rand(32, 6, generator=g) * 1.8 - 0.9).to(torch.float64)
    x = torch.randn(32, 6, generator=g, dtype=torch.float64)
    for i in reversed(range(s.num_steps)):
        x = s.step(consistent_eps(s, x, x0, i), i, x, generator=g)
    assert torch.allclose(x, x0, atol=1e-9)
