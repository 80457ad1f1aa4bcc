"""The gesture image the ACT + language + gesture baseline sees: the two clicked points, drawn.

Drawn by the same function as the video model's gesture images (``ttlib.data.gestures``): a white
canvas of the frame's size, a square at the pick point in red and one at the place point in green,
blurred with a Gaussian, sizes scaled from the official code's. Unlike the video model, which gets
one point per key frame, ACT gets both in one image.
"""
from __future__ import annotations

import torch

from ttlib.data.gestures import GREEN, RED, draw_points, to_uint8


def gesture_image(image_hw: tuple[int, int], pick_px, place_px) -> torch.Tensor:
    """(3, H, W) uint8: a red square at pick_px (x, y) and a green one at place_px, blurred."""
    return to_uint8(draw_points(image_hw, [(pick_px, RED), (place_px, GREEN)]))
