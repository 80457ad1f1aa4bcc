"""Image -> a grid of feature vectors of the model's width: the shared front end of every policy."""
from __future__ import annotations

import torch
from torch import nn

from .inputs import to_float_image
from .positions import sinusoidal_2d
from .resnet import ResNet18


class ImageEncoder(nn.Module):
    """(B, 3, H, W) uint8 or [0, 1] float -> features (B, h*w, dim) (h x w = 8 x 12 by default).

    A 1 x 1 convolution maps the ResNet's channels to the token width `dim` (as ACT does); with
    `spatial_pos` a fixed 2D sinusoidal encoding of each cell's row and column is added, so tokens
    pooled from the map still know where in the image they came from.
    """

    def __init__(self, cfg):
        super().__init__()
        self.backbone = ResNet18(cfg.resnet_width, cfg.resnet_stem_stride, cfg.resnet_maxpool,
                                 cfg.resnet_strides, cfg.norm)
        self.proj = nn.Conv2d(self.backbone.out_channels, cfg.dim, 1)
        self.feature_hw = self.backbone.feature_hw(cfg.image_hw)
        pos = sinusoidal_2d(*self.feature_hw, cfg.dim) if cfg.spatial_pos else torch.zeros(1, cfg.dim)
        self.register_buffer("pos", pos, persistent=False)

    def forward(self, images: torch.Tensor) -> torch.Tensor:
        # Frames stacked from (H, W, 3) arrays arrive channels-last; on an AVX2 CPU without AMX
        # (an AMD EPYC) torch 2.13's convolution backward on such a tensor corrupted
        # the heap and aborted the process, so the encoder always works on a contiguous copy.
        x = to_float_image(images).contiguous()
        fmap = self.proj(self.backbone(x))                          # [B, dim, h, w]
        return fmap.flatten(2).transpose(1, 2) + self.pos           # [B, h*w, dim]
