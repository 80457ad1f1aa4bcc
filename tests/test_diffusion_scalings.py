"""EDM's preconditioning satisfies its own design constraints; SVD's v-scaling is EDM's with sd = 1."""
import math

import pytest
import torch

from ttlib.diffusion import (edm_loss_weight, edm_scalings, karras_sigmas, sample_log_normal_sigmas,
                             v_loss_weight, v_scalings)

SIGMAS = torch.logspace(-3, 2, 41, dtype=torch.float64)


@pytest.mark.parametrize("sd", [0.5, 1.0, 2.0])
def test_network_input_has_unit_variance(sd):
    _, _, c_in, _ = edm_scalings(SIGMAS, sd)
    # Var(c_in (y + sigma n)) = c_in^2 (sd^2 + sigma^2)
    torch.testing.assert_close(c_in**2 * (sd**2 + SIGMAS**2), torch.ones_like(SIGMAS))


@pytest.mark.parametrize("sd", [0.5, 1.0, 2.0])
def test_training_target_has_unit_variance(sd):
    c_skip, c_out, _, _ = edm_scalings(SIGMAS, sd)
    # F_target = (y - c_skip (y + sigma n)) / c_out; y and n independent.
    var = ((1 - c_skip) ** 2 * sd**2 + c_skip**2 * SIGMAS**2) / c_out**2
    torch.testing.assert_close(var, torch.ones_like(SIGMAS))


def test_training_target_unit_variance_by_sampling():
    g = torch.Generator().manual_seed(0)
    sd, sigma = 0.5, 3.0
    y = sd * torch.randn(200_000, generator=g, dtype=torch.float64)
    n = torch.randn(200_000, generator=g, dtype=torch.float64)
    c_skip, c_out, c_in, _ = edm_scalings(torch.tensor(sigma, dtype=torch.float64), sd)
    x = y + sigma * n
    assert abs((c_in * x).var().item() - 1) < 0.02
    assert abs(((y - c_skip * x) / c_out).var().item() - 1) < 0.02


def test_c_skip_minimises_c_out():
    # EDM picks c_skip to make c_out (the amplification of the network's errors) as small as possible.
    sd, s = 0.5, torch.tensor(0.7, dtype=torch.float64)
    c_skip, c_out, _, _ = edm_scalings(s, sd)
    for delta in (-0.05, 0.05):
        other = c_skip + delta
        other_c_out = ((1 - other) ** 2 * sd**2 + other**2 * s**2).sqrt()
        assert other_c_out > c_out


def test_limits():
    c_skip, c_out, _, _ = edm_scalings(torch.tensor([1e-6, 1e6], dtype=torch.float64), 0.5)
    assert abs(c_skip[0] - 1) < 1e-9 and c_out[0] < 1e-5       # nearly clean: pass x through
    assert c_skip[1] < 1e-9 and abs(c_out[1] - 0.5) < 1e-6      # pure noise: predict y, scale sd
    assert edm_scalings(1.0, 0.5)[3].item() == 0.0               # c_noise = ln(1)/4


def test_v_scaling_is_edm_with_unit_sigma_data_and_flipped_c_out():
    e, v = edm_scalings(SIGMAS, 1.0), v_scalings(SIGMAS)
    torch.testing.assert_close(v[0], e[0])
    torch.testing.assert_close(v[1], -e[1])
    torch.testing.assert_close(v[2], e[2])
    torch.testing.assert_close(v[3], e[3])
    s = SIGMAS
    torch.testing.assert_close(v[0], 1 / (s**2 + 1))
    torch.testing.assert_close(v[1], -s / (s**2 + 1).sqrt())
    torch.testing.assert_close(v[3], s.log() / 4)


def test_v_network_target_is_velocity():
    # With c_out flipped, SVD's network target (y - c_skip x)/c_out is v = (n - s y)/sqrt(1 + s^2).
    g = torch.Generator().manual_seed(1)
    y, n = torch.randn(100, generator=g, dtype=torch.float64), torch.randn(100, generator=g, dtype=torch.float64)
    s = torch.tensor(1.7, dtype=torch.float64)
    c_skip, c_out, _, _ = v_scalings(s)
    target = (y - c_skip * (y + s * n)) / c_out
    torch.testing.assert_close(target, (n - s * y) / (1 + s**2).sqrt())


def test_loss_weights_are_inverse_c_out_squared():
    _, c_out, _, _ = edm_scalings(SIGMAS, 0.5)
    torch.testing.assert_close(edm_loss_weight(SIGMAS, 0.5), 1 / c_out**2)
    torch.testing.assert_close(v_loss_weight(SIGMAS), (1 + SIGMAS**2) / SIGMAS**2)


@pytest.mark.parametrize("bad", [0.0, -1.0, math.nan, torch.tensor([1.0, 0.0])])
def test_non_positive_sigma_is_refused(bad):
    for fn in (lambda s: edm_scalings(s, 0.5), v_scalings, lambda s: edm_loss_weight(s, 0.5)):
        with pytest.raises(ValueError, match="sigma"):
            fn(bad)
    with pytest.raises(ValueError, match="sigma_data"):
        edm_scalings(1.0, 0.0)


def test_karras_schedule_endpoints_and_order():
    s = karras_sigmas(18, 0.002, 80.0)
    assert s.shape == (19,)
    assert s[0].item() == pytest.approx(80.0, rel=1e-6)
    assert s[-2].item() == pytest.approx(0.002, rel=1e-5)
    assert s[-1].item() == 0
    assert (s[1:] < s[:-1]).all()
    one = karras_sigmas(1, 0.1, 10.0)
    assert one.tolist() == pytest.approx([10.0, 0.0])


def test_karras_rho_crowds_small_sigmas():
    # Larger rho: more of the steps sit at small sigma.
    assert (karras_sigmas(10, rho=7)[:-1] < 1).sum() > (karras_sigmas(10, rho=1)[:-1] < 1).sum()


def test_bad_schedules_are_refused():
    with pytest.raises(ValueError, match="sigma_min"):
        karras_sigmas(10, sigma_min=5.0, sigma_max=1.0)
    with pytest.raises(ValueError, match="sigma_min"):
        karras_sigmas(10, sigma_min=2.0, sigma_max=2.0)
    with pytest.raises(ValueError, match="sigma_min"):
        karras_sigmas(10, sigma_min=-0.1)
    with pytest.raises(ValueError, match="n"):
        karras_sigmas(0)


def test_log_normal_sigmas():
    g = torch.Generator().manual_seed(0)
    s = sample_log_normal_sigmas(50_000, -1.2, 1.2, generator=g)
    assert (s > 0).all()
    assert s.log().mean().item() == pytest.approx(-1.2, abs=0.03)
    assert s.log().std().item() == pytest.approx(1.2, abs=0.03)
    a = sample_log_normal_sigmas(5, 0.5, 1.4, generator=torch.Generator().manual_seed(3))
    b = sample_log_normal_sigmas(5, 0.5, 1.4, generator=torch.Generator().manual_seed(3))
    assert torch.equal(a, b)
    with pytest.raises(ValueError, match="p_std"):
        sample_log_normal_sigmas(5, 0.0, 0.0)
