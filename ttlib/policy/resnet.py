"""ResNet-18, written out and trained from scratch (no torchvision, no downloaded weights).

The paper feeds 256 x 384 frames to an ImageNet ResNet-18 and gets an 8 x 12 x 512 feature map
(five stride-2 steps: 256 / 32 = 8). Our frames are 64 x 96, four times smaller on each side, so we
keep the same 2-2-2-2 BasicBlock layout but drop two of the stride-2 steps, and the map is 8 x 12
again: stem stride 2, no max-pool, layers with strides (1, 2, 2, 1) gives 64 / 8 = 8.

Normalisation: GroupNorm, not BatchNorm. DiVA trains with batches of 8 (the paper's batch size):
BatchNorm's batch statistics are noisy at that size, and its running averages, learned on real
frames, would be applied at test time to frames the video model imagined. GroupNorm normalises each
image on its own, so training and inference compute the same thing. (``norm="batch"`` is there to
compare.)
"""
from __future__ import annotations

import torch
from torch import nn


def make_norm(kind: str, channels: int) -> nn.Module:
    """A normalisation layer: GroupNorm (8 groups, or fewer for thin layers) or BatchNorm."""
    if kind == "group":
        groups = min(8, channels)
        while channels % groups:
            groups -= 1
        return nn.GroupNorm(groups, channels)
    if kind == "batch":
        return nn.BatchNorm2d(channels)
    raise ValueError(f"norm must be 'group' or 'batch', got {kind!r}")


class BasicBlock(nn.Module):
    """Two 3 x 3 convolutions plus a shortcut: out = relu(x + F(x)).

    When the block changes resolution or width, the shortcut is a 1 x 1 convolution so the two
    branches can be added.
    """

    def __init__(self, in_ch: int, out_ch: int, stride: int = 1, norm: str = "group"):
        super().__init__()
        self.conv1 = nn.Conv2d(in_ch, out_ch, 3, stride=stride, padding=1, bias=False)
        self.norm1 = make_norm(norm, out_ch)
        self.conv2 = nn.Conv2d(out_ch, out_ch, 3, padding=1, bias=False)
        self.norm2 = make_norm(norm, out_ch)
        # Zero the last norm's scale: each block starts as the identity, which helps from scratch.
        nn.init.zeros_(self.norm2.weight)
        self.shortcut = nn.Identity()
        if stride != 1 or in_ch != out_ch:
            self.shortcut = nn.Sequential(
                nn.Conv2d(in_ch, out_ch, 1, stride=stride, bias=False), make_norm(norm, out_ch)
            )

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        y = torch.relu(self.norm1(self.conv1(x)))
        y = self.norm2(self.conv2(y))
        return torch.relu(y + self.shortcut(x))


class ResNet18(nn.Module):
    """ResNet-18 feature extractor: image (B, 3, H, W) -> feature map (B, 8 * width, h, w).

    width:       channels of the first stage; stages have width, 2w, 4w, 8w (ImageNet: 64 -> 512).
    stem_stride: stride of the first 7 x 7 convolution (ImageNet: 2).
    maxpool:     the 3 x 3 stride-2 max-pool after the stem (ImageNet: True).
    strides:     stride of the first block of each of the four stages (ImageNet: 1, 2, 2, 2).
    The defaults turn 64 x 96 into 8 x 12, as ImageNet's settings turn 256 x 384 into 8 x 12.
    """

    def __init__(self, width: int = 32, stem_stride: int = 2, maxpool: bool = False,
                 strides: tuple[int, ...] = (1, 2, 2, 1), norm: str = "group", in_channels: int = 3):
        super().__init__()
        if len(strides) != 4:
            raise ValueError(f"strides needs one entry per stage (4), got {strides}")
        self.stem = nn.Sequential(
            nn.Conv2d(in_channels, width, 7, stride=stem_stride, padding=3, bias=False),
            make_norm(norm, width),
            nn.ReLU(inplace=True),
            nn.MaxPool2d(3, stride=2, padding=1) if maxpool else nn.Identity(),
        )
        stages, ch = [], width
        for i, stride in enumerate(strides):
            out = width * 2**i
            stages.append(nn.Sequential(BasicBlock(ch, out, stride, norm), BasicBlock(out, out, 1, norm)))
            ch = out
        self.layers = nn.Sequential(*stages)
        self.out_channels = ch
        self.total_stride = stem_stride * (2 if maxpool else 1) * int(torch.tensor(strides).prod())

    def feature_hw(self, image_hw: tuple[int, int]) -> tuple[int, int]:
        """The feature map's (h, w) for an input of size image_hw (ceil division, like the convs)."""
        s = self.total_stride
        return (-(-image_hw[0] // s), -(-image_hw[1] // s))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.layers(self.stem(x))
