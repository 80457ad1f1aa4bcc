"""Classifier-free guidance: push the denoised estimate away from the unconditional one.

D_guided = D_uncond + scale * (D_cond - D_uncond). scale = 1 is the conditional model itself; larger
values follow the condition more closely at the cost of diversity. SVD (and This&That) ramp the
scale across the video's frames, from 1 at the first frame (given) to 3 at the last.
"""
from __future__ import annotations

import torch

from ._validate import as_tensor, check_output


def guidance_ramp(num_frames: int, lo: float = 1.0, hi: float = 3.0) -> torch.Tensor:
    """One guidance scale per frame, rising linearly from lo (first frame) to hi (last)."""
    if int(num_frames) != num_frames or num_frames < 1:
        raise ValueError(f"num_frames must be a positive integer, got {num_frames!r}")
    return torch.linspace(float(lo), float(hi), int(num_frames))


def guided(d_cond: torch.Tensor, d_uncond: torch.Tensor, scale, frame_axis: int = 1) -> torch.Tensor:
    """d_uncond + scale * (d_cond - d_uncond).

    scale: a number, or a 1-D tensor with one value per frame, applied along ``frame_axis`` of the
    video tensors (axis 1 for (B, T, C, H, W)).
    """
    if d_cond.shape != d_uncond.shape:
        raise ValueError(f"d_cond {tuple(d_cond.shape)} and d_uncond {tuple(d_uncond.shape)} must "
                         f"have the same shape")
    scale = as_tensor(scale, "scale").to(device=d_cond.device, dtype=d_cond.dtype)
    if scale.ndim == 1:
        axis = frame_axis % d_cond.ndim
        if scale.shape[0] != d_cond.shape[axis]:
            raise ValueError(f"scale has {scale.shape[0]} values but axis {frame_axis} (frames) of "
                             f"the input has {d_cond.shape[axis]}")
        shape = [1] * d_cond.ndim
        shape[axis] = -1
        scale = scale.reshape(shape)
    elif scale.ndim != 0:
        raise ValueError(f"scale must be a number or a 1-D tensor (one per frame), got shape "
                         f"{tuple(scale.shape)}")
    return d_uncond + scale * (d_cond - d_uncond)


def cfg_denoiser(cond_fn, uncond_fn, scale, frame_axis: int = 1):
    """A denoiser(x, sigma) that guides: evaluates cond_fn and uncond_fn (each a denoiser) and mixes.

    Costs two network evaluations per call (a real pipeline batches them into one).
    """
    def denoiser(x, sigma):
        d_cond = check_output(cond_fn(x, sigma), x, "cond_fn")
        d_uncond = check_output(uncond_fn(x, sigma), x, "uncond_fn")
        return guided(d_cond, d_uncond, scale, frame_axis)

    return denoiser
