r"""Preconditioning: how EDM scales the network's input, output and skip connection.

EDM writes the denoiser as :math:`D(x;\sigma) = c_{skip}(\sigma)\,x + c_{out}(\sigma)\,F(c_{in}(\sigma)\,x;
c_{noise}(\sigma))` where x = y + sigma * n is clean data y (std sigma_data) plus Gaussian noise. The
four factors are chosen so that

* the network's input ``c_in * x`` has unit variance at every sigma,
* its training target ``(y - c_skip x) / c_out`` has unit variance at every sigma,
* ``c_skip`` makes that target as small as possible, so the network's errors are amplified least.

Solving these gives the formulas in :func:`edm_scalings`. At small sigma c_skip -> 1 and c_out -> 0
(the input is already almost clean: pass it through); at large sigma c_skip -> 0 (predict y).
"""
from __future__ import annotations

import torch

from ._validate import positive


def edm_scalings(sigma, sigma_data: float = 0.5):
    """EDM's preconditioning (Karras et al. 2022, Table 1): ``(c_skip, c_out, c_in, c_noise)``.

    c_skip = sd^2 / (s^2 + sd^2), c_out = s sd / sqrt(s^2 + sd^2), c_in = 1 / sqrt(s^2 + sd^2),
    c_noise = ln(s) / 4, with s = sigma and sd = sigma_data (the data's standard deviation).
    ``sigma`` is a number or a tensor (> 0); the results have its shape.
    """
    s = positive(sigma, "sigma")
    sd = positive(sigma_data, "sigma_data").to(s.dtype)
    var = s**2 + sd**2
    c_skip = sd**2 / var
    c_out = s * sd / var.sqrt()
    c_in = 1 / var.sqrt()
    c_noise = s.log() / 4
    return c_skip, c_out, c_in, c_noise


def v_scalings(sigma):
    """Stable Video Diffusion's v-prediction scalings: ``(c_skip, c_out, c_in, c_noise)``.

    c_skip = 1/(s^2+1), c_out = -s/sqrt(s^2+1), c_in = 1/sqrt(s^2+1), c_noise = ln(s)/4.

    These are EDM's scalings with sigma_data = 1 (SVD's latents are scaled to about unit variance)
    with the sign of c_out flipped. Why the flip: with x = y + s n, the training target of the
    network, (y - c_skip x) / c_out, is for EDM (sd = 1) equal to (s y - n) / sqrt(1 + s^2), which is
    -v for the "velocity" v = alpha n - sigma_vp y of v-prediction (alpha = 1/sqrt(1+s^2),
    sigma_vp = s/sqrt(1+s^2)). Flipping c_out flips the target, so SVD's network predicts v itself
    (EDM's network would predict -v). D(x; s) is the same either way, so a v-model plugs into every
    EDM sampler unchanged.
    """
    c_skip, c_out, c_in, c_noise = edm_scalings(sigma, 1.0)
    return c_skip, -c_out, c_in, c_noise


def edm_loss_weight(sigma, sigma_data: float = 0.5):
    """EDM's loss weight lambda(s) = (s^2 + sd^2) / (s sd)^2 = 1 / c_out^2.

    With this weight, lambda * |D - y|^2 = |F - F_target|^2: every noise level contributes a loss
    of the same size (the effective target has unit variance).
    """
    s = positive(sigma, "sigma")
    sd = positive(sigma_data, "sigma_data").to(s.dtype)
    return (s**2 + sd**2) / (s * sd) ** 2


def v_loss_weight(sigma):
    """The v-variant weight (1 + s^2) / s^2: EDM's weight with sigma_data = 1 (again 1 / c_out^2)."""
    return edm_loss_weight(sigma, 1.0)
