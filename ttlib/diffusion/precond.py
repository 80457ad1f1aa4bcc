"""The preconditioned denoiser D built around a raw network F, and the training loss."""
from __future__ import annotations

import torch
from torch import nn

from ._validate import as_tensor, check_output, per_sample, positive
from .noise import sample_log_normal_sigmas
from .scalings import edm_loss_weight, edm_scalings, v_loss_weight, v_scalings


class Precond(nn.Module):
    """D(x; sigma) = c_skip x + c_out F(c_in x, c_noise, **cond), for EDM or SVD's v scalings.

    net: the raw network, called as ``net(x_in, c_noise, **cond)`` with c_noise of shape (B,);
    it returns a tensor shaped like x_in. scaling: ``"edm"`` (uses sigma_data) or ``"v"`` (SVD's
    v-prediction, which fixes sigma_data at 1). ``forward(x, sigma, **cond)``: sigma is a number
    or one value per sample.
    """

    def __init__(self, net: nn.Module, sigma_data: float = 0.5, scaling: str = "edm"):
        super().__init__()
        if scaling not in ("edm", "v"):
            raise ValueError(f"scaling must be 'edm' or 'v', got {scaling!r}")
        positive(sigma_data, "sigma_data")
        if scaling == "v" and sigma_data != 1.0:
            raise ValueError(f"scaling='v' implies sigma_data=1 (SVD scales its latents to unit "
                             f"variance), got sigma_data={sigma_data}")
        self.net, self.sigma_data, self.scaling = net, float(sigma_data), scaling

    def scalings(self, sigma):
        if self.scaling == "v":
            return v_scalings(sigma)
        return edm_scalings(sigma, self.sigma_data)

    def loss_weight(self, sigma):
        """1 / c_out^2: the weight that gives every noise level a unit-variance target."""
        if self.scaling == "v":
            return v_loss_weight(sigma)
        return edm_loss_weight(sigma, self.sigma_data)

    def forward(self, x: torch.Tensor, sigma, **cond) -> torch.Tensor:
        sigma = as_tensor(sigma, "sigma").to(device=x.device, dtype=x.dtype)
        if sigma.ndim == 0:
            sigma = sigma.expand(x.shape[0])
        c_skip, c_out, c_in, c_noise = (per_sample(c, x) for c in self.scalings(sigma))
        f = self.net(c_in * x, c_noise.flatten(), **cond)
        check_output(f, x, "net")
        # The network may run in bf16 under autocast; the skip connection stays in x's precision.
        return c_skip * x + c_out * f.to(x.dtype)


def edm_loss(denoiser, x0: torch.Tensor, sigmas: torch.Tensor, weight=None, noise=None,
             element_weight=None, **cond):
    """E[ weight(sigma) |D(x0 + sigma n; sigma) - x0|^2 ], averaged over the batch and elements.

    sigmas: one noise level per sample (B,). weight: a tensor (B,), a callable of sigma, or None for
    1. noise: the Gaussian n (drawn here when None). element_weight: None, or a tensor that
    broadcasts to x0 and multiplies each element's squared error before the mean (where in a
    sample the error counts more). ``cond`` is passed on to the denoiser.
    """
    sigmas = positive(sigmas, "sigmas").to(device=x0.device, dtype=x0.dtype)
    if sigmas.ndim != 1 or sigmas.shape[0] != x0.shape[0]:
        raise ValueError(f"sigmas must hold one noise level per sample: shape ({x0.shape[0]},), got "
                         f"{tuple(sigmas.shape)}")
    if noise is None:
        noise = torch.randn_like(x0)
    elif noise.shape != x0.shape:
        raise ValueError(f"noise must have the shape of x0 {tuple(x0.shape)}, got {tuple(noise.shape)}")
    s = per_sample(sigmas, x0)
    denoised = check_output(denoiser(x0 + s * noise, sigmas, **cond), x0, "denoiser")
    sq = (denoised - x0) ** 2
    if element_weight is not None:
        sq = sq * torch.broadcast_to(element_weight.to(sq), sq.shape)
    err = sq.flatten(1).mean(1)  # one number per sample
    if weight is None:
        w = torch.ones_like(sigmas)
    elif callable(weight):
        w = weight(sigmas)
    else:
        w = as_tensor(weight, "weight").to(err)
    return (w * err).mean()


class EDMLoss:
    """A ready ``loss_fn(model, batch)`` for :func:`ttlib.train.fit`: draw log-normal sigmas, weight 1/c_out^2.

    model: a :class:`Precond` (or a DDP around one). batch: a tensor of clean samples, or a tuple
    whose first entry is. The sigmas come from torch's global generator, which fit() seeds per step.
    Returns (loss, {"sigma_median": ...}).
    """

    def __init__(self, p_mean: float = -1.2, p_std: float = 1.2):
        if not p_std > 0:
            raise ValueError(f"p_std must be > 0, got {p_std!r}")
        self.p_mean, self.p_std = float(p_mean), float(p_std)

    def __call__(self, model: Precond, batch):
        x0 = batch[0] if isinstance(batch, (tuple, list)) else batch
        sigmas = sample_log_normal_sigmas(x0.shape[0], self.p_mean, self.p_std, device=x0.device)
        precond = getattr(model, "module", model)  # under DistributedDataParallel, the wrapped Precond
        loss = edm_loss(model, x0, sigmas, weight=precond.loss_weight)
        return loss, {"sigma_median": float(sigmas.median())}
