"""Small raw networks F(x_in, c_noise) for the course's own experiments: an MLP for 2D toys and a
tiny convolutional UNet for small frames. Wrap either in :class:`~ttlib.diffusion.precond.Precond`."""
from __future__ import annotations

import math

import torch
from torch import nn


class NoiseEmbedding(nn.Module):
    """c_noise (B,) -> (B, dim): sines and cosines at geometric frequencies, so the net can tell
    nearby noise levels apart (c_noise = ln(sigma)/4 spans only a few units)."""

    def __init__(self, dim: int = 32, max_freq: float = 16.0):
        super().__init__()
        if dim % 2:
            raise ValueError(f"dim must be even, got {dim}")
        freqs = torch.exp(torch.linspace(0, math.log(max_freq), dim // 2))
        self.register_buffer("freqs", freqs, persistent=False)

    def forward(self, c_noise: torch.Tensor) -> torch.Tensor:
        angle = c_noise.float()[:, None] * self.freqs
        return torch.cat([angle.sin(), angle.cos()], 1)


class ToyMLP(nn.Module):
    """F for points (B, dim): the input's Fourier features and the noise embedding, then a SiLU MLP.

    A plain MLP on two coordinates learns sharp functions (thin modes) very slowly, its "spectral
    bias"; sines and cosines of each coordinate at a few frequencies (up to input_max_freq) let it
    draw them in hundreds of steps instead of many thousands.
    """

    def __init__(self, dim: int = 2, hidden: int = 128, depth: int = 3, emb_dim: int = 32,
                 input_freqs: int = 8, input_max_freq: float = 16.0):
        super().__init__()
        self.embed = NoiseEmbedding(emb_dim)
        freqs = torch.exp(torch.linspace(0, math.log(input_max_freq), input_freqs))
        self.register_buffer("input_freqs", freqs, persistent=False)
        layers, width = [], dim * (1 + 2 * input_freqs) + emb_dim
        for _ in range(depth):
            layers += [nn.Linear(width, hidden), nn.SiLU()]
            width = hidden
        layers.append(nn.Linear(width, dim))
        self.mlp = nn.Sequential(*layers)

    def forward(self, x_in: torch.Tensor, c_noise: torch.Tensor) -> torch.Tensor:
        angle = (x_in[:, :, None] * self.input_freqs.to(x_in.dtype)).flatten(1)
        features = [x_in, angle.sin(), angle.cos(), self.embed(c_noise).to(x_in.dtype)]
        return self.mlp(torch.cat(features, 1))


class ResBlock(nn.Module):
    """conv -> add the noise embedding -> conv, with a skip connection."""

    def __init__(self, c_in: int, c_out: int, emb_dim: int):
        super().__init__()
        self.norm1 = nn.GroupNorm(min(8, c_in), c_in)
        self.conv1 = nn.Conv2d(c_in, c_out, 3, padding=1)
        self.emb = nn.Linear(emb_dim, c_out)
        self.norm2 = nn.GroupNorm(min(8, c_out), c_out)
        self.conv2 = nn.Conv2d(c_out, c_out, 3, padding=1)
        self.skip = nn.Conv2d(c_in, c_out, 1) if c_in != c_out else nn.Identity()

    def forward(self, x, emb):
        h = self.conv1(nn.functional.silu(self.norm1(x)))
        h = h + self.emb(emb)[:, :, None, None]
        h = self.conv2(nn.functional.silu(self.norm2(h)))
        return self.skip(x) + h


class TinyUNet(nn.Module):
    """F for images (B, C, H, W): one ResBlock per level, down by 2 between levels, skips across.

    channels: widths per level, e.g. (16, 32, 64); H and W must divide by 2^(levels - 1).
    """

    def __init__(self, in_channels: int = 3, channels=(16, 32, 64), emb_dim: int = 64):
        super().__init__()
        self.factor = 2 ** (len(channels) - 1)
        self.embed = nn.Sequential(NoiseEmbedding(emb_dim), nn.Linear(emb_dim, emb_dim), nn.SiLU())
        self.conv_in = nn.Conv2d(in_channels, channels[0], 3, padding=1)
        self.down = nn.ModuleList()
        for i, c in enumerate(channels):
            self.down.append(ResBlock(channels[max(i - 1, 0)], c, emb_dim))
        self.mid = ResBlock(channels[-1], channels[-1], emb_dim)
        self.up = nn.ModuleList()
        for i in reversed(range(len(channels))):
            c_below = channels[-1] if i == len(channels) - 1 else channels[i + 1]
            self.up.append(ResBlock(c_below + channels[i], channels[i], emb_dim))
        self.conv_out = nn.Conv2d(channels[0], in_channels, 3, padding=1)

    def forward(self, x_in: torch.Tensor, c_noise: torch.Tensor) -> torch.Tensor:
        h_, w_ = x_in.shape[-2:]
        if h_ % self.factor or w_ % self.factor:
            raise ValueError(f"image size {h_}x{w_} must divide by {self.factor} for this UNet")
        emb = self.embed(c_noise).to(x_in.dtype)
        h = self.conv_in(x_in)
        skips = []
        for i, block in enumerate(self.down):
            if i > 0:
                h = nn.functional.avg_pool2d(h, 2)
            h = block(h, emb)
            skips.append(h)
        h = self.mid(h, emb)
        for i, block in enumerate(self.up):
            if i > 0:
                h = nn.functional.interpolate(h, scale_factor=2, mode="nearest")
            h = block(torch.cat([h, skips.pop()], 1), emb)
        return self.conv_out(nn.functional.silu(h))
