"""Fixed sinusoidal encodings: how a transformer is told *where* (or *when*) a vector came from.

Attention is blind to order, so position is added to the vectors as sines and cosines of several
frequencies (Vaswani et al. 2017). DiVA uses three kinds: the goal frame's index in the plan
(temporal), an image position (2D, for feature maps), and the k fixed decoder queries.
"""
from __future__ import annotations

import math

import torch


def sinusoidal_1d(positions: torch.Tensor | int, dim: int, base: float = 10000.0) -> torch.Tensor:
    """[P] positions (or range(P) for an int) -> [P, dim]: sin on even channels, cos on odd ones."""
    if dim % 2:
        raise ValueError(f"sinusoidal encodings need an even dim, got {dim}")
    if isinstance(positions, int):
        positions = torch.arange(positions)
    pos = positions.float()[:, None]
    freq = torch.exp(-math.log(base) * torch.arange(0, dim, 2).float() / dim)[None, :]
    out = torch.zeros(len(pos), dim)
    out[:, 0::2] = torch.sin(pos * freq)
    out[:, 1::2] = torch.cos(pos * freq)
    return out


def sinusoidal_2d(h: int, w: int, dim: int) -> torch.Tensor:
    """[h*w, dim] for a row-major h x w grid: the first half encodes the row, the second the column."""
    if dim % 4:
        raise ValueError(f"2D sinusoidal encodings need dim divisible by 4, got {dim}")
    rows = sinusoidal_1d(h, dim // 2)               # [h, dim/2]
    cols = sinusoidal_1d(w, dim // 2)               # [w, dim/2]
    grid = torch.cat([rows[:, None, :].expand(h, w, -1), cols[None, :, :].expand(h, w, -1)], dim=-1)
    return grid.reshape(h * w, dim)
