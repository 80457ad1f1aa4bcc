"""One transformer block, used for every encoder and decoder layer of DiVA and ACT.

A block is: self-attention among the tokens x, then (if there is a context) cross-attention from x
to the context tokens, then a small MLP. Pre-norm (LayerNorm before each part, a residual around
it) trains stably from scratch without a warm-up. DiVA's encoder and decoder are the same block:
the encoder's context is the goal tokens, the decoder's is the encoder's output.
"""
from __future__ import annotations

import torch
from torch import nn


class Block(nn.Module):
    def __init__(self, dim: int, heads: int, ffn: int, cross: bool = True, dropout: float = 0.0):
        super().__init__()
        self.norm_self = nn.LayerNorm(dim)
        self.self_attn = nn.MultiheadAttention(dim, heads, dropout=dropout, batch_first=True)
        self.cross = cross
        if cross:
            self.norm_x = nn.LayerNorm(dim)
            self.norm_ctx = nn.LayerNorm(dim)
            self.cross_attn = nn.MultiheadAttention(dim, heads, dropout=dropout, batch_first=True)
        self.norm_ffn = nn.LayerNorm(dim)
        self.ffn = nn.Sequential(nn.Linear(dim, ffn), nn.GELU(), nn.Dropout(dropout), nn.Linear(ffn, dim))

    def forward(self, x: torch.Tensor, context: torch.Tensor | None = None,
                pad_mask: torch.Tensor | None = None) -> torch.Tensor:
        """x [B, T, D]; context [B, M, D] (needed when cross=True); pad_mask [B, T], True = ignore."""
        h = self.norm_self(x)
        x = x + self.self_attn(h, h, h, key_padding_mask=pad_mask, need_weights=False)[0]
        if self.cross:
            if context is None:
                raise ValueError("this block cross-attends: pass the context tokens")
            c = self.norm_ctx(context)
            x = x + self.cross_attn(self.norm_x(x), c, c, need_weights=False)[0]
        return x + self.ffn(self.norm_ffn(x))


class Stack(nn.Module):
    """`layers` Blocks in a row, then a final LayerNorm (pre-norm blocks leave x un-normalised)."""

    def __init__(self, layers: int, dim: int, heads: int, ffn: int, cross: bool, dropout: float = 0.0):
        super().__init__()
        self.blocks = nn.ModuleList(Block(dim, heads, ffn, cross, dropout) for _ in range(layers))
        self.norm = nn.LayerNorm(dim)

    def forward(self, x, context=None, pad_mask=None):
        for block in self.blocks:
            x = block(x, context, pad_mask)
        return self.norm(x)
