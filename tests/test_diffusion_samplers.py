"""Samplers checked against exact answers: with the ideal denoiser of a Gaussian the ODE has a closed
form, and with that of a mixture the samples must follow the mixture."""
import math

import pytest
import torch

from ttlib.diffusion import (euler_sample, euler_step, gaussian, heun_sample, heun_step,
                             karras_sigmas, moment_errors, ring_mixture)

pytestmark = pytest.mark.usefixtures("one_torch_thread")


def exact_ode_endpoint(x, var, sigma_max):
    """For y ~ N(0, var) (per coordinate) the probability-flow ODE keeps x / sqrt(var + sigma^2)
    constant, so x(0) = x(sigma_max) sqrt(var / (var + sigma_max^2))."""
    return x * math.sqrt(var / (var + sigma_max**2))


def test_gaussian_samples_have_the_data_distribution():
    cov = torch.tensor([[1.0, 0.6], [0.6, 0.5]], dtype=torch.float64)
    data = gaussian(torch.tensor([0.3, -1.0]), cov)
    g = torch.Generator().manual_seed(0)
    sig = karras_sigmas(64)  # enough steps that the sampler's own error is ~0.5%
    x = heun_sample(data, torch.randn(20_000, 2, generator=g, dtype=torch.float64) * sig[0], sig)
    # 20k samples: Monte-Carlo noise of the mean ~ 0.7% of the std, of the cov ~1%; 3% allowed
    assert (x.mean(0) - data.mean).abs().max() < 0.03
    assert (torch.cov(x.T) - cov).abs().max() < 0.03


def test_mixture_samples_have_the_data_distribution():
    mix = ring_mixture(k=8, radius=1.0, std=0.1)
    g = torch.Generator().manual_seed(1)
    sig = karras_sigmas(35)
    x = heun_sample(mix, torch.randn(20_000, 2, generator=g, dtype=torch.float64) * sig[0], sig)
    mean_err, std_err = moment_errors(x, mix.mean, mix.std)
    assert mean_err < 0.03 and std_err < 0.03
    # every mode gets its share (1/8 each; MC noise ~0.2%), and samples sit on the modes
    nearest = torch.cdist(x.float(), mix.means.float()).min(1)
    share = torch.bincount(nearest.indices, minlength=8).double() / len(x)
    assert (share - 1 / 8).abs().max() < 0.015
    assert nearest.values.pow(2).mean().sqrt() == pytest.approx(0.1 * math.sqrt(2), rel=0.05)


def test_heun_beats_euler_at_equal_evaluations():
    data = gaussian(torch.zeros(1), torch.eye(1) * 0.25)
    x = torch.linspace(-3, 3, 101, dtype=torch.float64)[:, None] * 80.0
    exact = exact_ode_endpoint(x, 0.25, 80.0)
    ratios = []
    # (at 10 steps / 19 evaluations Heun still loses here: its steps are too coarse to profit)
    for heun_steps in (18, 35, 64):
        heun, nfe = heun_sample(data, x, karras_sigmas(heun_steps), return_nfe=True)
        euler, nfe_e = euler_sample(data, x, karras_sigmas(nfe), return_nfe=True)
        assert nfe_e == nfe == 2 * heun_steps - 1
        ratios.append(((euler - exact).abs().max() / (heun - exact).abs().max()).item())
    # Heun wins at every budget, and by more the more evaluations are spent (second vs first order)
    assert min(ratios) > 1.3 and ratios == sorted(ratios) and ratios[-1] > 3, ratios


def test_heun_is_second_order():
    # Doubling the steps cuts Heun's error about 4x (Euler's about 2x).
    data = gaussian(torch.zeros(1), torch.eye(1))
    x = torch.full((1, 1), 40.0, dtype=torch.float64)
    exact = exact_ode_endpoint(x, 1.0, 80.0)
    err = [(heun_sample(data, x, karras_sigmas(n)) - exact).abs().item() for n in (16, 32)]
    assert 3.0 < err[0] / err[1] < 5.0


def test_nfe_counts():
    data = gaussian(torch.zeros(2), torch.eye(2))
    x = torch.randn(4, 2, dtype=torch.float64) * 80
    assert euler_sample(data, x, karras_sigmas(7), return_nfe=True)[1] == 7
    assert heun_sample(data, x, karras_sigmas(7), return_nfe=True)[1] == 13
    # a schedule that stops above 0 gets a correction on every step
    assert heun_sample(data, x, torch.tensor([80.0, 1.0, 0.1]), return_nfe=True)[1] == 4
    assert heun_sample(data, x, karras_sigmas(3), progress=True, return_nfe=True)[1] == 5


def test_heun_step_to_zero_is_an_euler_step():
    data = gaussian(torch.zeros(2), torch.eye(2))
    x = torch.randn(4, 2, dtype=torch.float64)
    torch.testing.assert_close(heun_step(data, x, 0.5, 0.0), euler_step(data, x, 0.5, 0.0))
    torch.testing.assert_close(euler_step(data, x, 0.5, 0.0), data(x, 0.5))  # the jump lands on D


def test_churn():
    data = gaussian(torch.zeros(2), torch.eye(2))
    x = torch.randn(64, 2, dtype=torch.float64) * 80
    sig = karras_sigmas(10)
    plain = heun_sample(data, x, sig)
    torch.testing.assert_close(heun_sample(data, x, sig, s_churn=0.0), plain)
    a = heun_sample(data, x, sig, s_churn=5, generator=torch.Generator().manual_seed(0))
    b = heun_sample(data, x, sig, s_churn=5, generator=torch.Generator().manual_seed(0))
    torch.testing.assert_close(a, b)
    assert not torch.allclose(a, plain)
    # the churn window: no level of the schedule inside [s_tmin, s_tmax] means no churn
    torch.testing.assert_close(heun_sample(data, x, sig, s_churn=5, s_tmin=200, s_tmax=300), plain)


def test_callback_sees_every_step():
    data = gaussian(torch.zeros(2), torch.eye(2))
    seen = []
    euler_sample(data, torch.randn(3, 2) * 80, karras_sigmas(5), callback=lambda i, s, x: seen.append(s))
    assert len(seen) == 5 and seen[-1] == 0


@pytest.mark.parametrize("sampler", [euler_sample, heun_sample])
def test_bad_input(sampler):
    data = gaussian(torch.zeros(2), torch.eye(2))
    x = torch.randn(4, 2)
    with pytest.raises(ValueError, match="sigmas"):
        sampler(data, x, torch.tensor([1.0, -0.5, 0.0]))
    with pytest.raises(ValueError, match="sigmas"):
        sampler(data, x, torch.tensor([0.0, 1.0]))
    with pytest.raises(ValueError, match="sigmas"):
        sampler(data, x, torch.tensor([1.0]))
    with pytest.raises(ValueError, match="denoiser"):
        sampler(lambda x, s: x[:, :1], x, karras_sigmas(3))
    with pytest.raises(ValueError, match="x"):
        sampler(data, [1.0, 2.0], karras_sigmas(3))
