"""Input checks shared by the diffusion modules: bad input gets a clear ValueError naming the argument."""
from __future__ import annotations

import torch


def as_tensor(value, name: str) -> torch.Tensor:
    """A float tensor from a Python number or tensor (default dtype for plain numbers)."""
    if isinstance(value, torch.Tensor):
        return value if value.is_floating_point() else value.to(torch.get_default_dtype())
    try:
        return torch.as_tensor(value, dtype=torch.get_default_dtype())
    except (TypeError, ValueError, RuntimeError):
        raise ValueError(f"{name} must be a number or a tensor of numbers, got {value!r}") from None


def positive(value, name: str) -> torch.Tensor:
    """``value`` as a tensor, every entry > 0 (NaN fails too); else ValueError naming ``name``."""
    t = as_tensor(value, name)
    bad = ~(t > 0)
    if bad.any():
        first = t[bad].flatten()[0].item()
        raise ValueError(f"{name} must be > 0 everywhere, got {first!r}"
                         f"{' (and more)' if bad.sum() > 1 else ''}")
    return t


def check_schedule(sigmas, name: str = "sigmas") -> torch.Tensor:
    """A sampling schedule: 1-D, at least 2 values, strictly decreasing, > 0 except a final 0."""
    s = as_tensor(sigmas, name)
    if s.ndim != 1 or s.numel() < 2:
        raise ValueError(f"{name} must be a 1-D schedule of at least 2 noise levels, got shape "
                         f"{tuple(s.shape)}")
    if not (s[:-1] > 0).all() or not (s[-1] >= 0):
        raise ValueError(f"{name} must be > 0 (only the last may be 0), got {s.tolist()}")
    if not (s[1:] < s[:-1]).all():
        raise ValueError(f"{name} must be strictly decreasing, got {s.tolist()}")
    return s


def check_output(out, x: torch.Tensor, who: str = "denoiser") -> torch.Tensor:
    """The denoiser must return a tensor shaped like its input x."""
    if not isinstance(out, torch.Tensor):
        raise ValueError(f"{who} must return a tensor, got {type(out).__name__}")
    if out.shape != x.shape:
        raise ValueError(f"{who} returned shape {tuple(out.shape)} for an input of shape "
                         f"{tuple(x.shape)}; D(x; sigma) must have the shape of x")
    return out


def per_sample(sigma: torch.Tensor, x: torch.Tensor) -> torch.Tensor:
    """Reshape a scalar or (B,) sigma so it broadcasts against x of shape (B, ...)."""
    if sigma.ndim == 0:
        return sigma
    if sigma.ndim != 1 or sigma.shape[0] not in (1, x.shape[0]):
        raise ValueError(f"sigma must be a number or one value per sample ({x.shape[0]}), got "
                         f"shape {tuple(sigma.shape)}")
    return sigma.reshape(-1, *([1] * (x.ndim - 1)))
