"""What the video UNet cross-attends to: the prompt's token states and the first frame's embedding.

This&That feeds SVD the CLIP text tokens (77 x 1024) and the CLIP image embedding of the first frame
(1 x 1024), concatenated and passed through a LayerNorm with no learned parameters (78 x 1024).
The course does the same with what it has offline: MiniLM's frozen token states (L x 384, from
``ttlib.text``) and a small image encoder trained with the UNet, projected to 1 x 384, giving a
context of (L + 1) x 384. A mask marks the real tokens (padding is not attended to).

Two modes: ``"VL"`` (vision + language, the paper's stage 1) and ``"V"`` (vision only: no text,
context 1 x 384), the paper's "Vision (V.)" baseline.

Conditioning dropout (for classifier-free guidance) follows SVD_Xtend's rule with one uniform draw
r per clip and d = 0.1: the context is zeroed when r < 2d, the first-frame latent when
d <= r < 3d (so 10% lose only the context, 10% both, 10% only the latent). The text goes with the
image embedding: the whole context, text and image token alike, is replaced by the null context,
exactly what the unconditional branch of guidance uses at sampling time (:meth:`null_context`).
"""
from __future__ import annotations

import torch
from torch import nn
from torch.nn import functional as F

from .blocks import group_norm
from .frames import check_frames

CONTEXT_DIM = 384
MODES = ("VL", "V")


class FirstFrameEncoder(nn.Module):
    """(B, 3, H, W) frames in [-1, 1] -> (B, 1, 384): strided convolutions, mean pool, linear.

    Stands in for SVD's frozen CLIP image encoder, which we cannot download; it has no
    pretraining, so it learns with the UNet what about the first frame matters for the plan.
    """

    def __init__(self, width: tuple = (32, 64, 128), dim: int = CONTEXT_DIM):
        super().__init__()
        layers, c_prev = [], 3
        for c in width:
            layers += [nn.Conv2d(c_prev, c, 3, stride=2, padding=1), group_norm(c), nn.SiLU()]
            c_prev = c
        self.convs = nn.Sequential(*layers)
        self.proj = nn.Linear(c_prev, dim)

    def forward(self, x_pm1: torch.Tensor) -> torch.Tensor:
        return self.proj(self.convs(x_pm1).mean(dim=(2, 3)))[:, None, :]


def check_prompts(prompts, batch: int) -> list[str]:
    """A list of ``batch`` non-empty strings (a single string is one prompt)."""
    if isinstance(prompts, str):
        prompts = [prompts]
    if prompts is None or not isinstance(prompts, (list, tuple)):
        raise ValueError(f"prompts must be a list of {batch} strings (mode 'VL'), got {prompts!r}; "
                         "for a vision-only model use mode='V'")
    if len(prompts) != batch:
        raise ValueError(f"got {len(prompts)} prompts for {batch} first frames: one prompt per clip")
    for p in prompts:
        if not isinstance(p, str) or not p.strip():
            raise ValueError(f"every prompt must be a non-empty string, got {p!r}; "
                             "for a vision-only model use mode='V'")
    return list(prompts)


class VideoConditioner(nn.Module):
    """``forward(first_frames, prompts) -> (context (B, L+1, 384), mask (B, L+1) bool)``.

    first_frames: (B, 3, H, W) uint8 or float in [0, 1]. The text encoder is frozen and its token
    states are cached per prompt (``ttlib.text`` keeps the cache); only the image encoder learns.
    """

    def __init__(self, image_hw=(64, 96), mode: str = "VL", text_len: int = 24,
                 image_width: tuple = (32, 64, 128)):
        super().__init__()
        if mode not in MODES:
            raise ValueError(f"mode must be one of {MODES} (vision + language, vision only), got {mode!r}")
        self.image_hw, self.mode, self.text_len = tuple(image_hw), mode, int(text_len)
        self.image_encoder = FirstFrameEncoder(image_width)

    @property
    def context_len(self) -> int:
        return self.text_len + 1 if self.mode == "VL" else 1

    def text_tokens(self, prompts: list[str]) -> tuple[torch.Tensor, torch.Tensor]:
        """Frozen MiniLM token states (B, text_len, 384) and their mask (True = real token)."""
        from ttlib.text import encode_tokens

        states, mask = encode_tokens(list(prompts), max_length=self.text_len)
        return states.detach(), mask

    def image_token(self, first_frames) -> torch.Tensor:
        x = check_frames(first_frames, self.image_hw, "first_frames", leading=1)
        dev = next(self.parameters()).device
        return self.image_encoder(x.to(dev))

    def forward(self, first_frames, prompts=None) -> tuple[torch.Tensor, torch.Tensor]:
        image = self.image_token(first_frames)                        # (B, 1, 384)
        b = image.shape[0]
        if self.mode == "V":
            tokens, mask = image, torch.ones(b, 1, dtype=torch.bool, device=image.device)
        else:
            states, text_mask = self.text_tokens(check_prompts(prompts, b))
            tokens = torch.cat([states.to(image), image], dim=1)          # [text ; image], as the paper
            mask = torch.cat([text_mask.to(image.device),
                              torch.ones(b, 1, dtype=torch.bool, device=image.device)], dim=1)
        return normalize_context(tokens), mask

    def null_context(self, batch: int, device=None) -> tuple[torch.Tensor, torch.Tensor]:
        """The unconditional context: zeros, every position attendable (guidance's other branch)."""
        device = device or next(self.parameters()).device
        return (torch.zeros(batch, self.context_len, CONTEXT_DIM, device=device),
                torch.ones(batch, self.context_len, dtype=torch.bool, device=device))


def normalize_context(tokens: torch.Tensor) -> torch.Tensor:
    """LayerNorm over each token's 384 features, with no learned scale or shift (as the official
    code, which builds a fresh LayerNorm at every call). Text states and the learned image token
    arrive at very different scales; this puts them on one footing."""
    return F.layer_norm(tokens, tokens.shape[-1:])


def conditioning_dropout(batch: int, p: float = 0.1, generator: torch.Generator | None = None):
    """SVD_Xtend's rule: one draw r ~ U(0, 1) per clip; returns (drop_context, drop_latent), (B,) bool.

    drop_context: r < 2p (the text and the image embedding); drop_latent: p <= r < 3p.
    """
    if not 0.0 <= p <= 1.0 / 3.0:
        raise ValueError(f"the dropout rate p must be in [0, 1/3] (3p is a probability), got {p}")
    r = torch.rand(batch, generator=generator)
    return r < 2 * p, (r >= p) & (r < 3 * p)


def apply_dropout(context, mask, first_latent, drop_context, drop_latent):
    """Zero the dropped clips' context (mask all True, like :meth:`VideoConditioner.null_context`)
    and first-frame latents; returns new tensors, the inputs are left as they were."""
    dc = drop_context.to(context.device)
    dl = drop_latent.to(first_latent.device)
    context = torch.where(dc[:, None, None], torch.zeros_like(context), context)
    mask = torch.where(dc[:, None], torch.ones_like(mask), mask)
    first_latent = torch.where(dl[:, None, None, None], torch.zeros_like(first_latent), first_latent)
    return context, mask, first_latent
