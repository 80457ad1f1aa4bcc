"""Exact denoisers (posterior means in closed form), toy data and the sliced Wasserstein distance."""
import math

import pytest
import torch

from ttlib.diffusion import (GaussianMixture, gaussian, moment_errors, ring_mixture, sample_toy,
                             sliced_wasserstein)

pytestmark = pytest.mark.usefixtures("one_torch_thread")


def test_gaussian_posterior_mean():
    cov = torch.tensor([[1.0, 0.3], [0.3, 0.4]], dtype=torch.float64)
    mu = torch.tensor([1.0, -2.0], dtype=torch.float64)
    data = gaussian(mu, cov)
    x = torch.randn(6, 2, dtype=torch.float64)
    s = 0.7
    expected = mu + (cov @ torch.linalg.inv(cov + s**2 * torch.eye(2, dtype=torch.float64)) @ (x - mu).T).T
    torch.testing.assert_close(data(x, s), expected)


def test_mixture_denoiser_matches_numerical_integration():
    # 1D mixture: E[y | x] = integral y p(y) N(x; y, s^2) dy / integral p(y) N(x; y, s^2) dy on a grid
    mix = GaussianMixture([0.3, 0.7], [[-1.0], [2.0]], [[[0.2]], [[0.5]]])
    grid = torch.linspace(-8, 10, 40_001, dtype=torch.float64)
    dens = sum(w * torch.exp(-0.5 * (grid - m[0]) ** 2 / c[0, 0]) / math.sqrt(2 * math.pi * c[0, 0])
               for w, m, c in zip(mix.weights, mix.means, mix.covs))
    for s in (0.1, 0.8, 3.0):
        x = torch.tensor([[-2.0], [0.3], [1.5], [4.0]], dtype=torch.float64)
        like = torch.exp(-0.5 * (x - grid) ** 2 / s**2)
        expected = (like * dens * grid).sum(1) / (like * dens).sum(1)
        torch.testing.assert_close(mix(x, s)[:, 0], expected, atol=1e-6, rtol=1e-6)


def test_mixture_denoiser_limits_and_per_sample_sigma():
    mix = ring_mixture(k=4, radius=2.0, std=0.1)
    x = torch.randn(5, 2, dtype=torch.float64)
    torch.testing.assert_close(mix(x, 1e4), mix.mean.expand(5, 2), atol=1e-6, rtol=0)  # all noise
    near = mix.means[:1] + 0.01
    torch.testing.assert_close(mix(near, 1e-4), near, atol=1e-6, rtol=0)              # no noise
    s = torch.tensor([0.1, 0.5, 1.0, 2.0, 4.0], dtype=torch.float64)
    one_by_one = torch.cat([mix(x[i:i + 1], s[i]) for i in range(5)])
    torch.testing.assert_close(mix(x, s), one_by_one)


def test_isotropic_fast_path_matches_the_general_formula():
    mix = ring_mixture(k=5, radius=1.5, std=0.2)
    general = GaussianMixture(mix.weights, mix.means, mix.covs)
    general._iso = None  # force the matrix formula
    x = 3 * torch.randn(50, 2, dtype=torch.float64)
    for s in (0.002, 0.5, torch.rand(50, dtype=torch.float64) * 10 + 0.01):
        torch.testing.assert_close(mix(x, s), general(x, s))


def test_mixture_moments():
    mix = ring_mixture(k=8, radius=1.0, std=0.1)
    torch.testing.assert_close(mix.mean, torch.zeros(2, dtype=torch.float64), atol=1e-12, rtol=0)
    torch.testing.assert_close(mix.std, torch.full((2,), math.sqrt(0.5 + 0.01), dtype=torch.float64))
    y = mix.sample(50_000, torch.Generator().manual_seed(0))
    mean_err, std_err = moment_errors(y, mix.mean, mix.std)
    assert mean_err < 0.015 and std_err < 0.015   # Monte-Carlo noise ~0.5% at 50k samples


def test_bad_input():
    with pytest.raises(ValueError, match="covs"):
        GaussianMixture([1.0], [[0.0, 0.0]], [[[1.0]]])
    with pytest.raises(ValueError, match="sigma"):
        ring_mixture()(torch.zeros(2, 2), 0.0)
    with pytest.raises(ValueError, match="x"):
        ring_mixture()(torch.zeros(2, 3), 1.0)
    with pytest.raises(ValueError, match="name"):
        sample_toy("spiral", 10)
    with pytest.raises(ValueError, match="a and b"):
        sliced_wasserstein(torch.zeros(3, 2), torch.zeros(3, 3))


@pytest.mark.parametrize("name", ["ring", "moons", "swiss_roll"])
def test_toys(name):
    a = sample_toy(name, 500, torch.Generator().manual_seed(0))
    b = sample_toy(name, 500, torch.Generator().manual_seed(0))
    assert a.shape == (500, 2) and torch.equal(a, b)
    assert 0.2 < a.std().item() < 2.0


def test_sliced_wasserstein():
    g = torch.Generator().manual_seed(0)
    a = torch.randn(1000, 2, generator=g)
    assert sliced_wasserstein(a, a, 64) == pytest.approx(0.0, abs=1e-9)
    # a shift by c moves every projection by c.theta: SW^2 = E[(c.theta)^2] = |c|^2 / 2 in 2D
    c = torch.tensor([1.0, -2.0])
    sw = sliced_wasserstein(a, a + c, 1000, generator=torch.Generator().manual_seed(1))
    assert sw == pytest.approx(c.norm().item() / math.sqrt(2), rel=0.04)  # 1000 directions: ~1% noise
    # unequal sizes are compared at common quantiles
    assert sliced_wasserstein(a, a[::2], 64) < 0.12
    sw_half = sliced_wasserstein(a, (a + c)[::2], 1000, generator=torch.Generator().manual_seed(1))
    assert sw_half == pytest.approx(sw, rel=0.05)
