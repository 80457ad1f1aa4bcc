r"""Samplers for the probability-flow ODE dx/dsigma = (x - D(x; sigma)) / sigma (EDM, section 3).

``denoiser(x, sigma)`` returns D(x; sigma), the model's estimate of the clean sample; ``sigma`` is a
tensor with one value per sample. A sampler starts at pure noise x ~ N(0, sigma_0^2 I) and follows a
decreasing schedule of noise levels (see :func:`~ttlib.diffusion.noise.karras_sigmas`) down to 0.

* Euler: one network evaluation (NFE) per step, first-order accurate.
* Heun (EDM Algorithm 2): an Euler step, then a correction with the slope at the end of the step;
  two evaluations per step except the last (to sigma = 0, where the slope is undefined). Second
  order: at equal evaluations it is much closer to the exact ODE solution.
* Stochastic Heun ("churn", EDM Algorithm 2 with S_churn > 0): before each step, add a little fresh
  noise (raise sigma by a factor 1 + gamma), which corrects errors made in earlier steps.
"""
from __future__ import annotations

import math

import torch
from tqdm.auto import tqdm

# EDM's churn window (Karras et al. 2022, table 5): fresh noise only for sigma in [0.05, 50], S_noise 1
EDM_CHURN_WINDOW = {"s_tmin": 0.05, "s_tmax": 50.0, "s_noise": 1.0}

from ._validate import check_output, check_schedule


def _evaluate(denoiser, x: torch.Tensor, sigma: float) -> torch.Tensor:
    """D(x; sigma) with sigma given per sample, and its shape checked."""
    s = torch.full((x.shape[0],), float(sigma), dtype=x.dtype, device=x.device)
    return check_output(denoiser(x, s), x, "denoiser")


def euler_step(denoiser, x: torch.Tensor, sigma: float, sigma_next: float) -> torch.Tensor:
    """One Euler step of the ODE from noise level sigma to sigma_next (one network evaluation)."""
    d = (x - _evaluate(denoiser, x, sigma)) / sigma  # the slope dx/dsigma at (x, sigma)
    return x + (sigma_next - sigma) * d


def heun_step(denoiser, x: torch.Tensor, sigma: float, sigma_next: float) -> torch.Tensor:
    """One Heun step from sigma to sigma_next: Euler, then average the slopes at both ends.

    Two network evaluations, or one when sigma_next == 0 (then it is a plain Euler step).
    """
    d = (x - _evaluate(denoiser, x, sigma)) / sigma
    x_next = x + (sigma_next - sigma) * d
    if sigma_next > 0:
        d_next = (x_next - _evaluate(denoiser, x_next, sigma_next)) / sigma_next
        x_next = x + (sigma_next - sigma) * (d + d_next) / 2
    return x_next


class _Counted:
    """Wraps a denoiser to count its calls (the cost of sampling is the number of evaluations)."""

    def __init__(self, denoiser):
        self.denoiser, self.nfe = denoiser, 0

    def __call__(self, x, sigma):
        self.nfe += 1
        return self.denoiser(x, sigma)


def _start(x, sigmas):
    if not isinstance(x, torch.Tensor) or not x.is_floating_point() or x.ndim < 1:
        raise ValueError("x must be a float tensor of shape (batch, ...) holding the starting noise")
    return check_schedule(sigmas).tolist()


@torch.no_grad()
def euler_sample(denoiser, x: torch.Tensor, sigmas, progress: bool = False, return_nfe: bool = False,
                 callback=None):
    """Solve the ODE with Euler steps along ``sigmas``.

    x: the starting point at noise level sigmas[0], i.e. ``torch.randn(shape) * sigmas[0]``.
    progress: show a tqdm bar. return_nfe: also return the number of network evaluations.
    callback(i, sigma, x): called after each step (e.g. to record the trajectory).
    Returns the sample (and the NFE count when asked).
    """
    sig = _start(x, sigmas)
    counted = _Counted(denoiser)
    for i in tqdm(range(len(sig) - 1), desc="euler", disable=not progress, leave=False):
        x = euler_step(counted, x, sig[i], sig[i + 1])
        if callback is not None:
            callback(i, sig[i + 1], x)
    return (x, counted.nfe) if return_nfe else x


@torch.no_grad()
def heun_sample(denoiser, x: torch.Tensor, sigmas, s_churn: float = 0.0, s_tmin: float = 0.0,
                s_tmax: float = math.inf, s_noise: float = 1.0, generator=None, progress: bool = False,
                return_nfe: bool = False, callback=None):
    """EDM's Algorithm 2: Heun steps along ``sigmas``, optionally stochastic.

    With s_churn = 0 (default) this is the deterministic Heun sampler. With s_churn > 0, each step
    whose sigma lies in [s_tmin, s_tmax] first raises the noise level by gamma = min(s_churn / N,
    sqrt(2) - 1) (N = number of steps), adding fresh noise of std s_noise * sqrt(sigma_hat^2 -
    sigma^2) from ``generator``. The Heun correction is applied on every step except one that ends
    at sigma = 0. Arguments x, progress, return_nfe, callback as in :func:`euler_sample`.
    """
    sig = _start(x, sigmas)
    if s_churn < 0 or s_noise < 0:
        raise ValueError(f"s_churn and s_noise must be >= 0, got {s_churn}, {s_noise}")
    n_steps = len(sig) - 1
    gamma_max = min(s_churn / n_steps, math.sqrt(2) - 1)
    counted = _Counted(denoiser)
    for i in tqdm(range(n_steps), desc="heun", disable=not progress, leave=False):
        sigma, sigma_next = sig[i], sig[i + 1]
        gamma = gamma_max if s_tmin <= sigma <= s_tmax else 0.0
        if gamma > 0:  # churn: step back up to a higher noise level with fresh noise
            sigma_hat = sigma * (1 + gamma)
            eps = torch.randn(x.shape, generator=generator, dtype=x.dtype, device=x.device)
            x = x + math.sqrt(sigma_hat**2 - sigma**2) * s_noise * eps
            sigma = sigma_hat
        x = heun_step(counted, x, sigma, sigma_next)
        if callback is not None:
            callback(i, sigma_next, x)
    return (x, counted.nfe) if return_nfe else x
