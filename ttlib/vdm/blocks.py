"""The convolutional pieces of the video UNet: embeddings, the alpha blender, residual blocks.

Frames are folded into the batch: a video batch (B, T, C, H, W) travels through the network as
(B*T, C, H, W), so every spatial layer is an ordinary image layer and treats each frame on its own.
Only the *temporal* layers unfold the frames again, mix them along T, and fold them back. Each
temporal layer sits right after a spatial one and the two outputs are mixed by an
:class:`AlphaBlender` (SVD's design): alpha = 1 would be a pure image model, frame by frame.
"""
from __future__ import annotations

import contextlib
import math

import torch
from torch import nn
from torch.nn import functional as F


def sinusoidal_embedding(values: torch.Tensor, dim: int, max_period: float = 10_000.0,
                         min_period: float | None = None) -> torch.Tensor:
    """Numbers (N,) -> (N, dim): cosines and sines at geometric frequencies (the transformer recipe).

    The frequencies run from 1 down to 1/max_period (angle = value * freq), so large values such as
    a motion bucket of 200 and small steps such as frame 3 vs frame 4 are both told apart. With
    ``min_period`` the highest frequency is 2*pi/min_period instead of 1: c_noise = ln(sigma)/4
    only spans a few units, so the noise embedding wants faster frequencies.
    """
    if dim % 2:
        raise ValueError(f"the embedding size must be even, got {dim}")
    half = dim // 2
    top = 1.0 if min_period is None else 2 * math.pi / min_period
    freqs = top * torch.exp(-math.log(max_period * top) * torch.arange(half, device=values.device)
                            / max(1, half - 1))
    angle = values.float().reshape(-1, 1) * freqs
    return torch.cat([angle.cos(), angle.sin()], dim=1)


def group_norm(channels: int) -> nn.GroupNorm:
    """GroupNorm with up to 32 groups (fewer for narrow layers, always dividing the channels)."""
    groups = math.gcd(channels, 32 if channels >= 64 else 8)
    return nn.GroupNorm(groups, channels, eps=1e-6)


# ---------------------------------------------------------------------------------------------
# The alpha blender

class AlphaBlender(nn.Module):
    """out = alpha * spatial + (1 - alpha) * temporal, alpha = sigmoid(m), m learned (starts at 0).

    SVD starts from an image model; the blender lets training decide per layer how much of the
    temporal path to use, starting from an even 0.5 mix. ``override`` (set by
    :func:`spatial_only`) pins alpha, e.g. to 1 to switch every temporal layer off.
    """

    def __init__(self, init_alpha: float = 0.5):
        super().__init__()
        if not 0.0 < init_alpha < 1.0:
            raise ValueError(f"init_alpha must be inside (0, 1), got {init_alpha}")
        self.mix_factor = nn.Parameter(torch.tensor(math.log(init_alpha / (1 - init_alpha))))
        self.override: float | None = None

    @property
    def alpha(self) -> torch.Tensor:
        if self.override is not None:
            return torch.tensor(float(self.override), device=self.mix_factor.device)
        return torch.sigmoid(self.mix_factor)

    def forward(self, spatial: torch.Tensor, temporal: torch.Tensor) -> torch.Tensor:
        a = self.alpha.to(spatial.dtype)
        return a * spatial + (1 - a) * temporal


@contextlib.contextmanager
def spatial_only(model: nn.Module, alpha: float = 1.0):
    """Within the block, every AlphaBlender of ``model`` uses ``alpha`` (1: temporal layers off)."""
    blenders = [m for m in model.modules() if isinstance(m, AlphaBlender)]
    old = [b.override for b in blenders]
    for b in blenders:
        b.override = alpha
    try:
        yield model
    finally:
        for b, o in zip(blenders, old):
            b.override = o


# ---------------------------------------------------------------------------------------------
# Folding frames in and out of the batch

def unfold_frames(x: torch.Tensor, num_frames: int) -> torch.Tensor:
    """(B*T, C, H, W) -> (B, C, T, H, W): the layout a convolution over frames wants."""
    bt, c, h, w = x.shape
    return x.reshape(bt // num_frames, num_frames, c, h, w).permute(0, 2, 1, 3, 4)


def fold_frames(x: torch.Tensor) -> torch.Tensor:
    """(B, C, T, H, W) -> (B*T, C, H, W)."""
    b, c, t, h, w = x.shape
    return x.permute(0, 2, 1, 3, 4).reshape(b * t, c, h, w)


# ---------------------------------------------------------------------------------------------
# Residual blocks

class ResBlock(nn.Module):
    """The spatial residual block: norm-SiLU-conv3x3, add the time embedding, norm-SiLU-conv3x3, skip.

    Works on (N, C, H, W) with N = B*T: each frame separately.
    """

    def __init__(self, c_in: int, c_out: int, emb_dim: int):
        super().__init__()
        self.norm1, self.conv1 = group_norm(c_in), nn.Conv2d(c_in, c_out, 3, padding=1)
        self.emb = nn.Linear(emb_dim, c_out)
        self.norm2, self.conv2 = group_norm(c_out), nn.Conv2d(c_out, c_out, 3, padding=1)
        self.skip = nn.Conv2d(c_in, c_out, 1) if c_in != c_out else nn.Identity()

    def forward(self, x: torch.Tensor, emb: torch.Tensor) -> torch.Tensor:
        h = self.conv1(F.silu(self.norm1(x)))
        h = h + self.emb(F.silu(emb))[:, :, None, None]
        h = self.conv2(F.silu(self.norm2(h)))
        return self.skip(x) + h


class TemporalResBlock(nn.Module):
    """The temporal residual block: the same recipe with 3 x 1 x 1 convolutions along the frames.

    Each pixel looks at itself in the previous and the next frame (zero padding at both ends), so
    stacking these blocks is how motion information travels between frames.
    """

    def __init__(self, channels: int, emb_dim: int):
        super().__init__()
        self.norm1 = group_norm(channels)
        self.conv1 = nn.Conv3d(channels, channels, (3, 1, 1), padding=(1, 0, 0))
        self.emb = nn.Linear(emb_dim, channels)
        self.norm2 = group_norm(channels)
        self.conv2 = nn.Conv3d(channels, channels, (3, 1, 1), padding=(1, 0, 0))

    def forward(self, x: torch.Tensor, emb: torch.Tensor, num_frames: int) -> torch.Tensor:
        v = unfold_frames(x, num_frames)                                   # (B, C, T, H, W)
        e = unfold_frames(self.emb(F.silu(emb))[:, :, None, None], num_frames)
        h = self.conv1(F.silu(self.norm1(v))) + e
        h = self.conv2(F.silu(self.norm2(h)))
        return fold_frames(v + h)


class SpatioTemporalResBlock(nn.Module):
    """A spatial ResBlock, then a TemporalResBlock on its output, the two blended by alpha."""

    def __init__(self, c_in: int, c_out: int, emb_dim: int):
        super().__init__()
        self.spatial = ResBlock(c_in, c_out, emb_dim)
        self.temporal = TemporalResBlock(c_out, emb_dim)
        self.blend = AlphaBlender()

    def forward(self, x: torch.Tensor, emb: torch.Tensor, num_frames: int) -> torch.Tensor:
        s = self.spatial(x, emb)
        return self.blend(s, self.temporal(s, emb, num_frames))


class Downsample(nn.Module):
    """Halve height and width with a strided 3 x 3 convolution."""

    def __init__(self, channels: int):
        super().__init__()
        self.conv = nn.Conv2d(channels, channels, 3, stride=2, padding=1)

    def forward(self, x):
        return self.conv(x)


class Upsample(nn.Module):
    """Double height and width by nearest-neighbour copying, without a convolution of its own.

    SVD follows the copy with a 3 x 3 convolution; here the next residual block's first
    convolution does that work. A convolution at the doubled size on the lower level's channels
    was the single most expensive layer of the small UNet (a tenth of its FLOPs).
    """

    def forward(self, x):
        return F.interpolate(x, scale_factor=2.0, mode="nearest")
