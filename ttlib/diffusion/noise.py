"""Noise levels: which sigmas the model trains on, and which ones a sampler walks through."""
from __future__ import annotations

import math

import torch

from ._validate import positive


def sample_log_normal_sigmas(n: int, p_mean: float = -1.2, p_std: float = 1.2, generator=None,
                             device=None) -> torch.Tensor:
    """Training noise levels: ln(sigma) ~ N(p_mean, p_std^2), ``n`` of them.

    EDM uses (-1.2, 1.2) for images; SVD_Xtend (0.7, 1.6) and This&That (0.5, 1.4) shift it to
    higher noise, where a video's large-scale motion is decided. The distribution says where the
    network spends its capacity: levels it rarely sees, it denoises badly.
    """
    if int(n) != n or n < 1:
        raise ValueError(f"n must be a positive integer, got {n!r}")
    if not p_std > 0:
        raise ValueError(f"p_std must be > 0, got {p_std!r}")
    z = torch.randn(int(n), generator=generator, device=device)
    return (p_mean + p_std * z).exp()


def karras_sigmas(n: int, sigma_min: float = 0.002, sigma_max: float = 80.0, rho: float = 7.0,
                  device=None) -> torch.Tensor:
    """EDM's sampling schedule: ``n`` noise levels from sigma_max down to sigma_min, then a final 0.

    sigma_i = (sigma_max^(1/rho) + i/(n-1) (sigma_min^(1/rho) - sigma_max^(1/rho)))^rho. A large rho
    crowds the steps near sigma_min, where the image's fine detail is decided (rho = 7 in EDM).
    Returns n + 1 values; a sampler with this schedule takes n steps.
    """
    if int(n) != n or n < 1:
        raise ValueError(f"n (the number of steps) must be a positive integer, got {n!r}")
    positive(sigma_min, "sigma_min")
    positive(sigma_max, "sigma_max")
    positive(rho, "rho")
    if sigma_min >= sigma_max:
        raise ValueError(f"sigma_min ({sigma_min}) must be smaller than sigma_max ({sigma_max})")
    n = int(n)
    ramp = torch.linspace(0, 1, n, dtype=torch.float64) if n > 1 else torch.zeros(1, dtype=torch.float64)
    lo, hi = sigma_min ** (1 / rho), sigma_max ** (1 / rho)
    sigmas = (hi + ramp * (lo - hi)) ** rho
    sigmas = torch.cat([sigmas, sigmas.new_zeros(1)])
    return sigmas.to(device=device, dtype=torch.get_default_dtype())
