"""The gesture image the ACT + language + gesture baseline sees: the two clicked points, drawn.

Drawn as the video model's gesture images are (see REFERENCES.md): a white canvas of the frame's
size, a square at the pick point in red and one at the place point in green, blurred with a
Gaussian. Sizes are the official code's (21 px squares, sigma 10 at 384 px wide), scaled to the
frame. Unlike the video model, which gets one point per key frame, ACT gets both in one image.
"""
from __future__ import annotations

import torch
import torch.nn.functional as F

RED, GREEN = (1.0, 0.0, 0.0), (0.0, 1.0, 0.0)


def _gaussian_blur(img: torch.Tensor, sigma: float) -> torch.Tensor:
    """Separable Gaussian blur of a (3, H, W) image, edges replicated."""
    r = max(1, int(round(3 * sigma)))
    x = torch.arange(-r, r + 1, dtype=torch.float32)
    k = torch.exp(-0.5 * (x / sigma) ** 2)
    k = k / k.sum()
    img = F.pad(img[None], (r, r, r, r), mode="replicate")
    img = F.conv2d(img, k.view(1, 1, 1, -1).expand(3, 1, 1, -1), groups=3)
    img = F.conv2d(img, k.view(1, 1, -1, 1).expand(3, 1, -1, 1), groups=3)
    return img[0]


def gesture_image(image_hw: tuple[int, int], pick_px, place_px) -> torch.Tensor:
    """(3, H, W) uint8: a red square at pick_px (x, y) and a green one at place_px, blurred."""
    H, W = image_hw
    img = torch.ones(3, H, W)
    side = max(3, round(21 * W / 384))
    for (x, y), colour in ((pick_px, RED), (place_px, GREEN)):
        if not (0 <= x < W and 0 <= y < H):
            raise ValueError(f"gesture point {(x, y)} is outside the {W} x {H} image")
        x0, y0 = int(round(x)) - side // 2, int(round(y)) - side // 2
        ys, xs = slice(max(0, y0), min(H, y0 + side)), slice(max(0, x0), min(W, x0 + side))
        img[:, ys, xs] = torch.tensor(colour)[:, None, None]
    img = _gaussian_blur(img, sigma=max(0.5, 10 * W / 384))
    return (img.clamp(0, 1) * 255).round().to(torch.uint8)
