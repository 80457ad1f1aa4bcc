"""The preconditioned wrapper, the training loss, guidance and the small networks."""
import pytest
import torch

from ttlib.diffusion import (EDMLoss, Precond, TinyUNet, ToyMLP, cfg_denoiser, edm_loss,
                             edm_loss_weight, edm_scalings, gaussian, guidance_ramp, guided,
                             ring_mixture, sample_log_normal_sigmas, v_scalings)

pytestmark = pytest.mark.usefixtures("one_torch_thread")


class Zero(torch.nn.Module):
    def forward(self, x_in, c_noise):
        return torch.zeros_like(x_in)


class Recorder(torch.nn.Module):
    """Returns a fixed output and remembers what it was given."""

    def __init__(self, out):
        super().__init__()
        self.out = out

    def forward(self, x_in, c_noise, **cond):
        self.seen = (x_in, c_noise, cond)
        return self.out


def test_precond_applies_the_scalings():
    x = torch.randn(3, 2, dtype=torch.float64)
    f = torch.randn(3, 2, dtype=torch.float64)
    sigma = torch.tensor([0.1, 1.0, 10.0], dtype=torch.float64)
    net = Recorder(f)
    d = Precond(net, sigma_data=0.5)(x, sigma, label="hi")
    c_skip, c_out, c_in, c_noise = (c[:, None] for c in edm_scalings(sigma, 0.5))
    torch.testing.assert_close(d, c_skip * x + c_out * f)
    torch.testing.assert_close(net.seen[0], c_in * x)
    torch.testing.assert_close(net.seen[1], c_noise[:, 0])
    assert net.seen[2] == {"label": "hi"}
    # a number for sigma is broadcast to every sample
    d1 = Precond(net, sigma_data=0.5)(x, 1.0)
    assert net.seen[1].shape == (3,)
    torch.testing.assert_close(d1[1], d[1])


def test_v_precond_equals_edm_with_unit_sigma_data_and_negated_net():
    x = torch.randn(4, 3, 5, 5)
    f = torch.randn(4, 3, 5, 5)
    sigma = torch.tensor([0.05, 0.5, 5.0, 50.0])
    dv = Precond(Recorder(f), scaling="v", sigma_data=1.0)(x, sigma)
    de = Precond(Recorder(-f), scaling="edm", sigma_data=1.0)(x, sigma)
    torch.testing.assert_close(dv, de)
    c_skip, c_out, _, _ = v_scalings(sigma)
    torch.testing.assert_close(dv, c_skip[:, None, None, None] * x + c_out[:, None, None, None] * f)


def test_zero_net_passes_x_through_c_skip():
    x = torch.randn(5, 2)
    d = Precond(Zero(), sigma_data=0.5)(x, 0.01)
    torch.testing.assert_close(d, x * 0.25 / (0.25 + 1e-4))


def test_weighted_loss_of_the_exact_denoiser_is_one_at_every_sigma():
    # For y ~ N(0, sd^2) the ideal denoiser's error has variance c_out^2, the weight is 1/c_out^2.
    sd = 0.5
    data = gaussian(torch.zeros(4), torch.eye(4) * sd**2)
    g = torch.Generator().manual_seed(0)
    for sigma in (0.01, 0.3, 3.0, 30.0):
        y = data.sample(20_000, g).double()
        s = torch.full((len(y),), sigma, dtype=torch.float64)
        noise = torch.randn(y.shape, generator=g, dtype=torch.float64)
        loss = edm_loss(data, y, s, weight=lambda s: edm_loss_weight(s, sd), noise=noise)
        assert loss.item() == pytest.approx(1.0, rel=0.03)


def test_edm_loss_element_weight():
    x0, s, noise = torch.randn(3, 2, 4), torch.tensor([0.5, 1.0, 2.0]), torch.randn(3, 2, 4)
    denoiser = lambda x, sigma: 0.5 * x  # noqa: E731
    plain = edm_loss(denoiser, x0, s, noise=noise)
    assert torch.allclose(edm_loss(denoiser, x0, s, noise=noise, element_weight=torch.ones(1, 2, 4)), plain)
    w = torch.zeros(3, 2, 4)
    w[:, 0] = 2.0                                     # only the first row counts, twice
    err = (denoiser(x0 + s[:, None, None] * noise, s) - x0) ** 2
    assert torch.allclose(edm_loss(denoiser, x0, s, noise=noise, element_weight=w), (2 * err[:, 0]).sum() / err.numel())


def test_edm_loss_trains_a_toy_model():
    # On the ring of Gaussians, F = 0 (D = c_skip x) scores 1.0 on the weighted loss and the exact
    # denoiser about 0.75; a small MLP must get most of the way in a few hundred steps.
    torch.manual_seed(0)
    mix = ring_mixture()
    model = Precond(ToyMLP(dim=2, hidden=64, depth=3), sigma_data=mix.sigma_data)
    opt = torch.optim.Adam(model.parameters(), lr=3e-3)
    loss_fn = EDMLoss(p_mean=-1.2, p_std=1.2)
    losses = []
    for _ in range(300):
        loss, info = loss_fn(model, (mix.sample(256),))
        opt.zero_grad()
        loss.backward()
        opt.step()
        losses.append(loss.item())
    assert "sigma_median" in info
    y = mix.sample(20_000, torch.Generator().manual_seed(1))
    s = sample_log_normal_sigmas(20_000, -1.2, 1.2, generator=torch.Generator().manual_seed(2))
    ideal = edm_loss(mix, y, s, weight=model.loss_weight).item()
    assert 0.7 < ideal < 0.8
    assert sum(losses[-50:]) / 50 < ideal + 0.1


def test_bad_input_to_the_loss_and_wrapper():
    model = Precond(ToyMLP(dim=2, hidden=8, depth=1))
    x0 = torch.randn(4, 2)
    with pytest.raises(ValueError, match="sigmas"):
        edm_loss(model, x0, torch.tensor([1.0, 1.0, 0.0, 1.0]))
    with pytest.raises(ValueError, match="sigmas"):
        edm_loss(model, x0, torch.ones(3))
    with pytest.raises(ValueError, match="denoiser"):
        edm_loss(lambda x, s: x[:2], x0, torch.ones(4))
    with pytest.raises(ValueError, match="net"):
        Precond(Recorder(torch.zeros(4, 3)))(x0, 1.0)
    with pytest.raises(ValueError, match="sigma"):
        model(x0, -1.0)
    with pytest.raises(ValueError, match="scaling"):
        Precond(Zero(), scaling="eps")
    with pytest.raises(ValueError, match="sigma_data"):
        Precond(Zero(), sigma_data=0.5, scaling="v")


def test_networks_keep_the_shape():
    c = sample_log_normal_sigmas(2).log() / 4
    assert ToyMLP(dim=2)(torch.randn(2, 2), c).shape == (2, 2)
    unet = TinyUNet(3, channels=(8, 16), emb_dim=16)
    assert unet(torch.randn(2, 3, 16, 24), c).shape == (2, 3, 16, 24)
    with pytest.raises(ValueError, match="divide"):
        unet(torch.randn(2, 3, 15, 24), c)


def test_guidance():
    cond, uncond = torch.full((2, 4, 3), 2.0), torch.full((2, 4, 3), 1.0)
    torch.testing.assert_close(guided(cond, uncond, 1.0), cond)
    torch.testing.assert_close(guided(cond, uncond, 0.0), uncond)
    torch.testing.assert_close(guided(cond, uncond, 3.0), torch.full((2, 4, 3), 4.0))
    ramp = guidance_ramp(4)
    torch.testing.assert_close(ramp, torch.tensor([1.0, 5 / 3, 7 / 3, 3.0]))
    out = guided(cond, uncond, ramp)  # frames on axis 1
    torch.testing.assert_close(out[0, :, 0], 1.0 + ramp)
    out_last = guided(cond.transpose(1, 2), uncond.transpose(1, 2), ramp, frame_axis=-1)
    torch.testing.assert_close(out_last[0, 0], 1.0 + ramp)
    with pytest.raises(ValueError, match="scale"):
        guided(cond, uncond, guidance_ramp(5))
    with pytest.raises(ValueError, match="d_cond"):
        guided(cond, uncond[:, :2], 1.0)
    den = cfg_denoiser(lambda x, s: x * 2, lambda x, s: x, guidance_ramp(4))
    torch.testing.assert_close(den(torch.ones(2, 4, 3), 1.0)[1, :, 2], 1 + ramp)
    with pytest.raises(ValueError, match="uncond_fn"):
        cfg_denoiser(lambda x, s: x, lambda x, s: x[:1], 2.0)(torch.ones(2, 4, 3), 1.0)
    with pytest.raises(ValueError, match="num_frames"):
        guidance_ramp(0)
