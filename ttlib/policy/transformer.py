"""One transformer block, used for every encoder and decoder layer of DiVA and ACT.

A block is: self-attention among the tokens x, then (if there is a context) cross-attention from x
to the context tokens, then a small MLP. Pre-norm (LayerNorm before each part, a residual around
it) trains stably from scratch without a warm-up. DiVA's encoder and decoder are the same block:
the encoder's context is the goal tokens, the decoder's is the encoder's output.
"""
from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn


class Attention(nn.Module):
    """Multi-head attention: each query token takes a weighted average of the value tokens, with
    weights softmax(q . k / sqrt(d)), in `heads` independent subspaces of the width."""

    def __init__(self, dim: int, heads: int, dropout: float = 0.0):
        super().__init__()
        if dim % heads:
            raise ValueError(f"width {dim} must divide into {heads} heads")
        self.heads, self.dropout = heads, dropout
        self.q = nn.Linear(dim, dim)
        self.kv = nn.Linear(dim, 2 * dim)       # keys and values in one matrix product
        self.out = nn.Linear(dim, dim)

    def forward(self, x: torch.Tensor, context: torch.Tensor, pad_mask: torch.Tensor | None = None):
        """x [B, T, D] attends to context [B, M, D]; pad_mask [B, M], True = a token to ignore."""
        B, T, D = x.shape
        split = lambda t: t.view(B, t.shape[1], self.heads, D // self.heads).transpose(1, 2)
        q = split(self.q(x))
        k, v = (split(t) for t in self.kv(context).chunk(2, dim=-1))
        allowed = None if pad_mask is None else ~pad_mask[:, None, None, :]   # [B, 1, 1, M]
        y = F.scaled_dot_product_attention(q, k, v, attn_mask=allowed,
                                           dropout_p=self.dropout if self.training else 0.0)
        return self.out(y.transpose(1, 2).reshape(B, T, D))


class Block(nn.Module):
    def __init__(self, dim: int, heads: int, ffn: int, cross: bool = True, dropout: float = 0.0):
        super().__init__()
        self.norm_self = nn.LayerNorm(dim)
        self.self_attn = Attention(dim, heads, dropout)
        self.cross = cross
        if cross:
            self.norm_x = nn.LayerNorm(dim)
            self.norm_ctx = nn.LayerNorm(dim)
            self.cross_attn = Attention(dim, heads, dropout)
        self.norm_ffn = nn.LayerNorm(dim)
        self.ffn = nn.Sequential(nn.Linear(dim, ffn), nn.GELU(), nn.Dropout(dropout), nn.Linear(ffn, dim))

    def forward(self, x: torch.Tensor, context: torch.Tensor | None = None,
                pad_mask: torch.Tensor | None = None, context_pad_mask: torch.Tensor | None = None
                ) -> torch.Tensor:
        """x [B, T, D]; context [B, M, D] (needed when cross=True). pad_mask [B, T] and
        context_pad_mask [B, M] mark padding tokens (True = ignore), e.g. the end of a short prompt."""
        h = self.norm_self(x)
        x = x + self.self_attn(h, h, pad_mask)
        if self.cross:
            if context is None:
                raise ValueError("this block cross-attends: pass the context tokens")
            c = self.norm_ctx(context)
            x = x + self.cross_attn(self.norm_x(x), c, context_pad_mask)
        return x + self.ffn(self.norm_ffn(x))


class Stack(nn.Module):
    """`layers` Blocks in a row, then a final LayerNorm (pre-norm blocks leave x un-normalised)."""

    def __init__(self, layers: int, dim: int, heads: int, ffn: int, cross: bool, dropout: float = 0.0):
        super().__init__()
        self.blocks = nn.ModuleList(Block(dim, heads, ffn, cross, dropout) for _ in range(layers))
        self.norm = nn.LayerNorm(dim)

    def forward(self, x, context=None, pad_mask=None, context_pad_mask=None):
        for block in self.blocks:
            x = block(x, context, pad_mask, context_pad_mask)
        return self.norm(x)
