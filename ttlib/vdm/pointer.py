"""The pointer: what "this" looks like, read from the first frame at the first click, added to the words.

Why: the course's V+L UNet draws the moved block from its prompt's colour and shape words; its
locator head learned to find the named block from them (``ttlib.vdm.locator``). With the deictic
prompt "put this to there" the words name nothing. A gesture branch beside that UNet learns where
the block is and where it goes (the arm takes the gestured block and sets *a* block down on the
goal), but the block it sets down takes whatever colour the noise favours: nothing carries the
picked block's look from the first frame to the goal (notes/LOG.md, the pictures of the deictic
plans). SVD's UNet, pretrained on millions of videos, carries an object's look without help; a
UNet trained on 400 demonstrations with the colour always in the words does not.

So the branch gains a path for the look: the first-frame latent around the "this" point, through a
small MLP, added to every token of the context (text ; image token) that the UNet and the branch
cross-attend to. Adding p to every token adds W_v p to every cross-attention's output and p to
the pooled context: the same routes the colour words take. The MLP's last layer starts at zero,
so a fresh pointer changes nothing (the combined model is still the stage-1 UNet, tested).

Where "this" is comes from the gesture latents themselves (no extra input): of the frames that
carry a point the earliest is "this" (the red point comes first, ``ttlib.data.gestures``), and in
its latent the square stands out from the blank background; the pointer reads a softmax over the
cells of that contrast:

    a(cell) = softmax_cells( ||z_this(cell) - median_cells z_this|| / (tau * max) )
    p = MLP( sum_cells a(cell) * unfold3x3(z_0)(cell) )          (B, context_dim)
"""
from __future__ import annotations

import torch
from torch import nn
from torch.nn import functional as F

TAU = 0.1        # the softmax's temperature against the largest contrast: the square's cells only
PATCH = 3        # the first-frame latent read in a 3 x 3 cell patch: a block is about 2 x 2 cells


def this_weights(gesture: torch.Tensor) -> torch.Tensor:
    """gesture (B, T, C, h, w) latents, zero in frames without a point -> (B, h, w) weights summing to
    1, peaked on the "this" square (the earliest frame that carries a point). A clip without any
    point gets uniform weights."""
    if gesture.dim() != 5:
        raise ValueError(f"gesture latents must be (B, T, C, h, w), got {tuple(gesture.shape)}")
    b, t, _, h, w = gesture.shape
    g = gesture.float()
    carries = g.flatten(2).abs().amax(-1) > 0                                  # (B, T)
    first = torch.where(carries.any(1), carries.float().argmax(1), torch.zeros(b, dtype=torch.long,
                                                                                  device=g.device))
    z = g[torch.arange(b, device=g.device), first]                             # (B, C, h, w)
    background = z.flatten(2).median(-1).values[:, :, None, None]
    contrast = (z - background).norm(dim=1).flatten(1)                         # (B, h*w)
    scale = contrast.amax(-1, keepdim=True).clamp(min=1e-6)
    weights = torch.softmax(contrast / (TAU * scale), dim=-1)
    weights = torch.where(carries.any(1)[:, None], weights, torch.full_like(weights, 1.0 / (h * w)))
    return weights.reshape(b, h, w)


class PointerToken(nn.Module):
    """(first-frame latent (B, C, h, w), gesture latents (B, T, C, h, w)) -> (B, context_dim): the
    look of the block under "this", to be added to every context token. Starts at exactly zero."""

    def __init__(self, latent_channels: int, context_dim: int, hidden: int = 256):
        super().__init__()
        self.mlp = nn.Sequential(nn.Linear(latent_channels * PATCH * PATCH, hidden), nn.SiLU(),
                                 nn.Linear(hidden, hidden), nn.SiLU(), nn.Linear(hidden, context_dim))
        nn.init.zeros_(self.mlp[-1].weight)
        nn.init.zeros_(self.mlp[-1].bias)

    def forward(self, first_latent: torch.Tensor, gesture: torch.Tensor) -> torch.Tensor:
        a = this_weights(gesture)                                                  # (B, h, w)
        patches = F.unfold(first_latent.float(), PATCH, padding=PATCH // 2)       # (B, C*9, h*w)
        read = (patches * a.flatten(1)[:, None]).sum(-1)                          # (B, C*9)
        return self.mlp(read)
