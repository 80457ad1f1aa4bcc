"""Checking frames on their way into the video model, so a wrong size or type fails early and says
what was expected. The video model's frames are channel-first, (..., 3, H, W), either uint8 in
[0, 255] (as the episodes store them) or float in [0, 1]; inside, they become float in [-1, 1].
"""
from __future__ import annotations

import numpy as np
import torch


def frames_to_tensor(frames) -> torch.Tensor:
    """Episode frames (..., H, W, 3) uint8 (numpy or torch) -> channel-first (..., 3, H, W) uint8."""
    t = torch.as_tensor(np.asarray(frames)) if not isinstance(frames, torch.Tensor) else frames
    if t.ndim < 3 or t.shape[-1] != 3:
        raise ValueError(f"episode frames must be (..., H, W, 3), got {tuple(t.shape)}")
    return t.movedim(-1, -3).contiguous()


def check_frames(frames, image_hw: tuple[int, int], name: str = "frames",
                 leading: int | None = None) -> torch.Tensor:
    """Validate channel-first frames and return them as float in [-1, 1].

    ``leading``: how many dimensions come before (3, H, W) (1 for (B, 3, H, W), 2 for videos);
    None accepts any number >= 1.
    """
    if not isinstance(frames, torch.Tensor):
        frames = torch.as_tensor(np.asarray(frames))
    h, w = image_hw
    want = f"(B, 3, {h}, {w})" if leading == 1 else (
        f"(B, T, 3, {h}, {w})" if leading == 2 else f"(..., 3, {h}, {w})")
    shape = tuple(frames.shape)
    bad_rank = frames.ndim < 4 if leading is None else frames.ndim != leading + 3
    if bad_rank or shape[-3:] != (3, h, w):
        hint = ""
        if len(shape) >= 3 and shape[-1] == 3 and shape[-3:-1] == (h, w):
            hint = " They look channel-last (..., H, W, 3): use ttlib.vdm.frames.frames_to_tensor."
        elif len(shape) >= 3 and shape[-3] == 3:
            hint = f" Resize them to {h} x {w} (the size the model was built for)."
        raise ValueError(f"{name} must be {want} uint8 or float in [0, 1], got shape {shape}.{hint}")
    if frames.dtype == torch.uint8:
        return frames.float() / 127.5 - 1.0
    if not torch.is_floating_point(frames):
        raise ValueError(f"{name} must be uint8 in [0, 255] or float in [0, 1], got dtype {frames.dtype}")
    lo, hi = float(frames.min()), float(frames.max())
    if lo < -1e-3 or hi > 1.0 + 1e-3:
        hint = " (values up to 255: pass them as uint8)" if hi > 1.5 else ""
        raise ValueError(f"float {name} must lie in [0, 1], got values in [{lo:.3g}, {hi:.3g}]{hint}")
    return frames.float() * 2.0 - 1.0


def to_uint8(frames_pm1: torch.Tensor) -> torch.Tensor:
    """Float frames in [-1, 1] -> uint8 in [0, 255] (clipped, rounded)."""
    return ((frames_pm1.clamp(-1, 1) + 1) * 127.5).round().to(torch.uint8)
