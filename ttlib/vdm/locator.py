"""A second task for the video UNet: point at the named block, and at where it must go.

Why (notes/LOG.md): the V+L model reads its prompt (the loss with the right prompt
is 5-10 % lower than with another scene's) but does not use it to choose *which* block moves: the
block that leaves is the one the first frame and the noise favour, whatever the prompt names. In
a clip the moved block is 1-2 latent cells of 16 x 24, so the diffusion loss pays little for the
wrong block. DiVA had the same kind of gap with the cube's yaw, closed by a head that
predicts, from the shared features, the one fact every sample of a demonstration carries.

Here that fact is the task's two points: the picked block's start and its goal, both known from
the simulator (``ttlib.eval.alignment.intent_of``). A 1 x 1 convolution on the UNet's last
full-resolution features gives two maps of logits over the latent cells, read on the clip's first
frame (where is the named block?) and on its last (where does it end?). The loss is the cross-entropy
between each map's softmax and a small Gaussian around the true cell:

    L_locate = - sum_cells q(cell) log softmax(logits)(cell),   q ~ N(true cell, 0.75^2) normalised

At high noise the frames say nothing, so only the prompt and the first frame can answer: the
features the denoiser shares with the head must then hold which block the words name. Clips whose
context was dropped (the unconditional branch) are left out of it: without words there is no answer.

The track: the pick map read on *every* frame, against where the named block is in
that frame (from the simulator's block poses, ``ttlib.vdm.clips.block_track``). The two points say
which block and where it ends; the track says how it gets there, frame by frame, which is what the
plans lacked (the block left its start and faded instead of being carried). It adds no weights: the
same head's first map, asked of frames 1..T-1 too.
"""
from __future__ import annotations

import torch
from torch import nn
from torch.nn import functional as F

POINTS = ("pick", "goal")
TARGET_SIGMA_CELLS = 0.75     # the soft target's spread: a block is ~2 x 2 latent cells


class BlockLocator(nn.Module):
    """Features (B*T, C, h, w) of T frames -> the logits of the two points (B, 2, h*w): the pick map
    of frame 0 and the goal map of frame T - 1; and of the track (B, T, h*w): the pick map of every
    frame. One pass of the head over all the frames gives both."""

    def __init__(self, channels: int):
        super().__init__()
        self.net = nn.Sequential(nn.GroupNorm(min(8, channels), channels), nn.SiLU(),
                                 nn.Conv2d(channels, channels, 1), nn.SiLU(),
                                 nn.Conv2d(channels, len(POINTS), 1))

    def forward(self, features: torch.Tensor, num_frames: int) -> tuple[torch.Tensor, torch.Tensor]:
        bt = features.shape[0]
        maps = self.net(features.float()).reshape(bt // num_frames, num_frames, len(POINTS), -1)
        points = torch.stack([maps[:, 0, 0], maps[:, -1, 1]], 1)     # (B, 2, h*w)
        return points, maps[:, :, 0]                                  # and the track (B, T, h*w)


def pixels_to_cells(points: torch.Tensor, image_hw, latent_hw) -> tuple[torch.Tensor, torch.Tensor]:
    """Pixels (..., 2) as (x right, y down) -> (rows, columns) in latent cells (continuous): the
    centre of pixel p lies at (p + 1/2) / scale - 1/2 cells."""
    sy, sx = image_hw[0] / latent_hw[0], image_hw[1] / latent_hw[1]
    return (points[..., 1] + 0.5) / sy - 0.5, (points[..., 0] + 0.5) / sx - 0.5


def pixel_to_cell(px, image_hw, latent_hw) -> tuple[float, float]:
    """One pixel (x, y) of the frame -> its (row, column) in latent cells (continuous)."""
    r, c = pixels_to_cells(torch.tensor([float(px[0]), float(px[1])]), image_hw, latent_hw)
    return float(r), float(c)


def target_maps(points: torch.Tensor, image_hw, latent_hw, sigma: float = TARGET_SIGMA_CELLS) -> torch.Tensor:
    """points (B, 2, 2): pick and goal pixels (x, y) -> soft targets (B, 2, h*w), each summing to 1."""
    if points.ndim != 3 or points.shape[1:] != (2, 2):
        raise ValueError(f"points must be (B, 2, 2): pick and goal as (x, y) pixels, got {tuple(points.shape)}")
    return point_maps(points, image_hw, latent_hw, sigma)


def point_maps(points: torch.Tensor, image_hw, latent_hw, sigma: float = TARGET_SIGMA_CELLS) -> torch.Tensor:
    """points (B, K, 2), any K pixels (x, y) each (the track: K = T frames) -> soft targets
    (B, K, h*w), each a Gaussian of ``sigma`` cells around its point, summing to 1."""
    if points.ndim != 3 or points.shape[-1] != 2:
        raise ValueError(f"points must be (B, K, 2) pixels (x, y), got {tuple(points.shape)}")
    q = cell_bumps(points, image_hw, latent_hw, sigma).flatten(2)          # (B, K, h*w)
    return q / q.sum(-1, keepdim=True).clamp(min=1e-12)


def cell_bumps(points: torch.Tensor, image_hw, latent_hw, sigma: float) -> torch.Tensor:
    """Pixels (..., 2) -> (..., h, w): a Gaussian of ``sigma`` cells with peak 1 around each point's
    latent cell (the locator's targets and the block weights of ``ttlib.vdm.model`` both use it)."""
    h, w = latent_hw
    rows, cols = pixels_to_cells(points.float(), image_hw, latent_hw)
    r = torch.arange(h, dtype=torch.float32, device=points.device)[:, None]
    c = torch.arange(w, dtype=torch.float32, device=points.device)[None, :]
    d2 = (r - rows[..., None, None]) ** 2 + (c - cols[..., None, None]) ** 2
    return torch.exp(-0.5 * d2 / sigma ** 2)


def locator_loss(logits: torch.Tensor, targets: torch.Tensor, keep: torch.Tensor | None = None) -> torch.Tensor:
    """Cross-entropy of each map (B, K, h*w) against its soft target, averaged over the K maps and
    the kept clips."""
    if logits.shape != targets.shape:
        raise ValueError(f"logits {tuple(logits.shape)} and targets {tuple(targets.shape)} differ")
    ce = -(targets * F.log_softmax(logits.float(), -1)).sum(-1).mean(-1)      # (B,)
    if keep is None:
        return ce.mean()
    keep = keep.to(ce.device).float()
    return (ce * keep).sum() / keep.sum().clamp(min=1.0)


def predicted_cells(logits: torch.Tensor, latent_hw) -> torch.Tensor:
    """logits (B, K, h*w) -> the most likely (row, column) of each map, (B, K, 2) long."""
    idx = logits.argmax(-1)
    return torch.stack([idx // latent_hw[1], idx % latent_hw[1]], -1)


def flip_points(points: torch.Tensor, flipped: torch.Tensor, width: int) -> torch.Tensor:
    """Mirror the x of the points (B, K, 2) of the clips whose frames were flipped left-right."""
    out = points.clone()
    out[flipped, :, 0] = width - 1 - out[flipped, :, 0]
    return out
