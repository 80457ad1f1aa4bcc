"""TokenLearner v1.1 (Ryoo et al. 2021; the version RT-1 uses): many feature vectors -> S tokens.

Each of the S tokens is a weighted average of the feature map's h*w vectors. A small MLP looks at
every position and scores it once per token; a softmax over positions turns each token's scores
into weights that sum to 1. So every learned token is a convex combination of the input features:
the module chooses *where to look*, S times, and keeps what it finds there unchanged.
DiVA uses it to shrink each 8 x 12 = 96-vector frame to 16 tokens, so many goal frames stay cheap.
"""
from __future__ import annotations

import torch
from torch import nn


class TokenLearner(nn.Module):
    """[B, h*w, C] -> tokens [B, S, C] and attention maps [B, S, h*w] (each row sums to 1)."""

    def __init__(self, dim: int, num_tokens: int = 16, hidden: int = 64):
        super().__init__()
        self.num_tokens = num_tokens
        self.norm = nn.LayerNorm(dim)  # over channels: scores should not depend on feature scale
        self.score = nn.Sequential(nn.Linear(dim, hidden), nn.GELU(), nn.Linear(hidden, num_tokens))

    def forward(self, features: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        if features.dim() != 3:
            raise ValueError(f"TokenLearner expects features [B, h*w, C], got {tuple(features.shape)}")
        logits = self.score(self.norm(features))          # [B, h*w, S]: one score per position and token
        attn = logits.transpose(1, 2).softmax(dim=-1)      # [B, S, h*w]: softmax over positions
        tokens = attn @ features                           # weighted sum of the un-normalised features
        return tokens, attn
