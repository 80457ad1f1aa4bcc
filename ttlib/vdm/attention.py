"""The attention pieces of the video UNet: a spatial transformer (self-attention over the pixels of
one frame, cross-attention to the context of text and first-frame tokens) followed by a temporal
transformer (self-attention of each pixel over the frames), the two blended by alpha.

Attention over every pixel costs (h*w)^2 per frame, which is why the UNet uses these blocks only at
its lower resolutions (8 x 12 and 4 x 6 latents): at 16 x 24 they would dominate a CPU step.
"""
from __future__ import annotations

import torch
from torch import nn
from torch.nn import functional as F

from .blocks import AlphaBlender, group_norm, sinusoidal_embedding


class Attention(nn.Module):
    """Multi-head attention of queries (N, Lq, C) over keys/values (N, Lk, C_kv).

    ``kv_repeat``: the keys come in per video (B, Lk, C_kv) and are shared by its ``kv_repeat``
    frames; they are projected once per video, then repeated, which saves T-1 projections.
    ``mask`` (B, Lk) bool, True = a real token that may be attended to.
    """

    def __init__(self, dim: int, heads: int, kv_dim: int | None = None):
        super().__init__()
        if dim % heads:
            raise ValueError(f"attention width {dim} must divide into {heads} heads")
        self.heads = heads
        self.q = nn.Linear(dim, dim, bias=False)
        self.kv = nn.Linear(kv_dim or dim, 2 * dim, bias=False)
        self.out = nn.Linear(dim, dim)

    def forward(self, x, context=None, mask=None, kv_repeat: int = 1):
        context = x if context is None else context
        n, lq, c = x.shape
        q = self.q(x)
        k, v = self.kv(context).chunk(2, dim=-1)
        if kv_repeat > 1:
            k, v = k.repeat_interleave(kv_repeat, 0), v.repeat_interleave(kv_repeat, 0)
            mask = mask.repeat_interleave(kv_repeat, 0) if mask is not None else None

        def heads(t):
            return t.reshape(t.shape[0], t.shape[1], self.heads, c // self.heads).transpose(1, 2)

        attn_mask = mask[:, None, None, :] if mask is not None else None
        o = F.scaled_dot_product_attention(heads(q), heads(k), heads(v), attn_mask=attn_mask)
        return self.out(o.transpose(1, 2).reshape(n, lq, c))


class FeedForward(nn.Module):
    """Per-token MLP with a GELU, 4x wide."""

    def __init__(self, dim: int, mult: int = 4):
        super().__init__()
        self.net = nn.Sequential(nn.Linear(dim, mult * dim), nn.GELU(), nn.Linear(mult * dim, dim))

    def forward(self, x):
        return self.net(x)


class SpatialTransformerBlock(nn.Module):
    """Pre-norm: self-attention over the pixels of a frame, cross-attention to the context, MLP."""

    def __init__(self, dim: int, heads: int, context_dim: int):
        super().__init__()
        self.norm1, self.self_attn = nn.LayerNorm(dim), Attention(dim, heads)
        self.norm2, self.cross_attn = nn.LayerNorm(dim), Attention(dim, heads, kv_dim=context_dim)
        self.norm3, self.ff = nn.LayerNorm(dim), FeedForward(dim)

    def forward(self, x, context, mask, num_frames):
        x = x + self.self_attn(self.norm1(x))
        x = x + self.cross_attn(self.norm2(x), context, mask, kv_repeat=num_frames)
        return x + self.ff(self.norm3(x))


class TemporalTransformerBlock(nn.Module):
    """Pre-norm: self-attention of one pixel over the T frames, then an MLP. (N = B*h*w, T, C)."""

    def __init__(self, dim: int, heads: int):
        super().__init__()
        self.norm1, self.attn = nn.LayerNorm(dim), Attention(dim, heads)
        self.norm2, self.ff = nn.LayerNorm(dim), FeedForward(dim)

    def forward(self, x):
        x = x + self.attn(self.norm1(x))
        return x + self.ff(self.norm2(x))


class SpatioTemporalTransformer(nn.Module):
    """(B*T, C, h, w) -> same shape. Spatial block, then temporal block over frames, blended by alpha.

    The temporal branch gets a frame-index embedding (sinusoidal -> MLP) added to its tokens:
    self-attention alone is blind to order, and a plan must know which frame comes first.
    """

    def __init__(self, dim: int, heads: int, context_dim: int):
        super().__init__()
        self.dim = dim
        self.norm = group_norm(dim)
        self.proj_in = nn.Linear(dim, dim)
        self.spatial = SpatialTransformerBlock(dim, heads, context_dim)
        self.frame_pos = nn.Sequential(nn.Linear(dim, dim), nn.SiLU(), nn.Linear(dim, dim))
        self.temporal = TemporalTransformerBlock(dim, heads)
        self.blend = AlphaBlender()
        self.proj_out = nn.Linear(dim, dim)

    def forward(self, x, context, mask, num_frames: int):
        bt, c, h, w = x.shape
        b = bt // num_frames
        tokens = self.proj_in(self.norm(x).flatten(2).transpose(1, 2))        # (B*T, h*w, C)
        s = self.spatial(tokens, context, mask, num_frames)
        # (B*T, hw, C) -> (B*hw, T, C): each pixel becomes a sequence over the frames.
        seq = s.reshape(b, num_frames, h * w, c).transpose(1, 2).reshape(b * h * w, num_frames, c)
        frame_idx = torch.arange(num_frames, device=x.device)
        seq = seq + self.frame_pos(sinusoidal_embedding(frame_idx, c).to(seq.dtype))[None]
        t = self.temporal(seq)
        t = t.reshape(b, h * w, num_frames, c).transpose(1, 2).reshape(bt, h * w, c)
        mixed = self.proj_out(self.blend(s, t))
        return x + mixed.transpose(1, 2).reshape(bt, c, h, w)


class CrossAttentionOnly(nn.Module):
    """(B*T, C, h, w) -> same shape: every pixel attends to the context, and that is all (no
    self-attention over the pixels, no temporal part, no MLP).

    Its cost is (h*w) x L per frame, not (h*w)^2, so it fits at the full latent resolution (16 x 24),
    where a 5 cm block covers about 2 x 2 latent pixels and its colour is still its own: the place
    where "the red cube" can be matched to the pixels that show it. ``UNetConfig(attention=("cross",
    True, True))`` puts one after each res block of level 0. Its output projection starts
    at zero, so a model initialised from one without it starts out the same.
    """

    def __init__(self, dim: int, heads: int, context_dim: int):
        super().__init__()
        self.norm = nn.LayerNorm(dim)
        self.attn = Attention(dim, heads, kv_dim=context_dim)
        nn.init.zeros_(self.attn.out.weight)
        nn.init.zeros_(self.attn.out.bias)

    def forward(self, x, context, mask, num_frames: int):
        bt, c, h, w = x.shape
        tokens = self.norm(x.flatten(2).transpose(1, 2))                   # (B*T, h*w, C)
        o = self.attn(tokens, context, mask, kv_repeat=num_frames)
        return x + o.transpose(1, 2).reshape(bt, c, h, w)
