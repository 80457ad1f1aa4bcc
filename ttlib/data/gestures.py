"""Gesture images: the two clicked points ("this" and "there") drawn as pictures a network can read.

One drawing function serves both users of a gesture:

* the gesture ControlNet (``ttlib.vdm.controlnet``, notebook 03) gets one point per key frame: the
  clip frame nearest the grasp carries "this" (red), the frame nearest the release carries "there"
  (green), every other frame is zeros;
* the ACT + language + gesture baseline (``ttlib.policy.gesture_input``) gets both points in one image.

Each point is a square on a white canvas, blurred with an isotropic Gaussian (MotionCtrl's dilation,
which This&That adopts so that a one-pixel click becomes a blob a convolution can find). The official
code draws 21 px squares blurred with sigma 10 on a 384 px wide frame; the course scales both to its
frame width (5 px and 2.5 px at 96 px wide):

    side  = max(3, round(21 * W / 384))          sigma = max(0.5, 10 * W / 384)

Points are (x, y) pixels of the frame, x to the right, y down, pixel centres at integers (as
``ttlib.sim.camera`` projects them). Two points on the same pixel are allowed: "pick this up and put
it back" is a gesture too; the two frames still tell them apart.
"""
from __future__ import annotations

import math

import torch
import torch.nn.functional as F

RED, GREEN = (1.0, 0.0, 0.0), (0.0, 1.0, 0.0)
OFFICIAL_WIDTH, OFFICIAL_SIDE, OFFICIAL_SIGMA = 384, 21, 10.0


def square_side(width: int, scale: float = 1.0) -> int:
    """The side of a gesture square in pixels at a frame ``width`` (``scale``: 0.5 / 2 for the
    half- and double-size ablations)."""
    return max(3, round(OFFICIAL_SIDE * scale * width / OFFICIAL_WIDTH))


def blur_sigma(width: int, scale: float = 1.0) -> float:
    return max(0.5, OFFICIAL_SIGMA * scale * width / OFFICIAL_WIDTH)


def check_point(point, image_hw, name: str = "point") -> tuple[float, float]:
    """A point as (x, y) floats inside the frame; a clear error for anything else."""
    h, w = image_hw
    try:
        x, y = (float(v) for v in point)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be two numbers (x, y) in pixels of the {w} x {h} frame, got "
                         f"{point!r}") from None
    if not (math.isfinite(x) and math.isfinite(y)):
        raise ValueError(f"{name} {(x, y)} is not a finite pixel: give (x, y) with 0 <= x < {w}, "
                         f"0 <= y < {h}")
    if not (-0.5 <= x < w - 0.5 and -0.5 <= y < h - 0.5):
        raise ValueError(f"{name} {(x, y)} is outside the {w} x {h} frame: x must lie in [0, {w - 1}] "
                         f"and y in [0, {h - 1}] (x to the right, y down)")
    return x, y


def check_gesture(gesture, image_hw) -> tuple[tuple[float, float], tuple[float, float]]:
    """(pick_px, place_px) -> two checked points; the order is "this" (what to pick) then "there"."""
    if isinstance(gesture, dict):
        raise ValueError("gesture must be (pick_px, place_px), two (x, y) points in that order, not a "
                         "dict; from an episode use (ep.gesture['pick_px'], ep.gesture['place_px'])")
    try:
        pick, place = gesture
    except (TypeError, ValueError):
        raise ValueError(f"gesture must be (pick_px, place_px): two (x, y) points, 'this' then "
                         f"'there', got {gesture!r}") from None
    return check_point(pick, image_hw, "pick_px ('this')"), check_point(place, image_hw,
                                                                          "place_px ('there')")


def gaussian_blur(img: torch.Tensor, sigma: float) -> torch.Tensor:
    """Separable Gaussian blur of a (C, H, W) image, edges replicated."""
    r = max(1, int(round(3 * sigma)))
    x = torch.arange(-r, r + 1, dtype=torch.float32)
    k = torch.exp(-0.5 * (x / sigma) ** 2)
    k = k / k.sum()
    c = img.shape[0]
    out = F.pad(img[None].float(), (r, r, r, r), mode="replicate")
    out = F.conv2d(out, k.view(1, 1, 1, -1).expand(c, 1, 1, -1), groups=c)
    out = F.conv2d(out, k.view(1, 1, -1, 1).expand(c, 1, -1, 1), groups=c)
    return out[0]


def draw_points(image_hw, points_and_colours, scale: float = 1.0) -> torch.Tensor:
    """(3, H, W) float in [0, 1]: a white canvas with a square of each (point, rgb) pair, blurred."""
    h, w = image_hw
    img = torch.ones(3, h, w)
    side = square_side(w, scale)
    for point, colour in points_and_colours:
        x, y = check_point(point, image_hw)
        x0, y0 = int(round(x)) - side // 2, int(round(y)) - side // 2
        ys, xs = slice(max(0, y0), min(h, y0 + side)), slice(max(0, x0), min(w, x0 + side))
        img[:, ys, xs] = torch.tensor(colour)[:, None, None]
    return gaussian_blur(img, blur_sigma(w, scale)).clamp(0, 1)


def to_uint8(img: torch.Tensor) -> torch.Tensor:
    return (img.clamp(0, 1) * 255).round().to(torch.uint8)


def key_frames(clip_index, pick_frame: int, place_frame: int) -> tuple[int, int]:
    """The clip frames that carry the two points: the ones nearest the episode's grasp and release
    steps (``clip_index``: the episode step of each clip frame, as ``ttlib.vdm.clips.clip_indices``).

    Frame 0 is the given first frame, so a point never lands there; the red point always comes
    before the green one (the paper's rule), so when both are nearest the same frame they are
    moved apart by one."""
    idx = torch.as_tensor(clip_index).long()
    t = len(idx)
    if t < 3:
        raise ValueError(f"a gesture clip needs at least 3 frames (the first and two key frames), got {t}")
    i = int((idx - int(pick_frame)).abs().argmin())
    j = int((idx - int(place_frame)).abs().argmin())
    i, j = max(1, i), max(1, j)
    if j <= i:
        i, j = (i, i + 1) if i + 1 < t else (i - 1, i)
    return i, j


def gesture_clip(image_hw, pick_px, place_px, frames: tuple[int, int], num_frames: int,
                 scale: float = 1.0) -> tuple[torch.Tensor, torch.Tensor]:
    """The gesture of a clip in pixel space: (images (2, 3, H, W) in [0, 1], frames (2,) long).

    images[0] is "this" (red) for clip frame frames[0], images[1] "there" (green) for frames[1]; the
    other frames carry nothing (the ControlNet gets zero latents there, see
    ``ttlib.vdm.controlnet.gesture_latents``)."""
    i, j = (int(f) for f in frames)
    if not 0 < i < j < num_frames:
        raise ValueError(f"the key frames must satisfy 0 < first < second < {num_frames} (red before "
                         f"green, never on the given frame 0), got {frames}")
    red = draw_points(image_hw, [(pick_px, RED)], scale)
    green = draw_points(image_hw, [(place_px, GREEN)], scale)
    return torch.stack([red, green]), torch.tensor([i, j])
