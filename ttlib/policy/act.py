"""ACT baselines (Zhao et al. 2023): the same ResNet and transformer budget as DiVA, no video plan.

    act_v:   the live frame's 96 feature vectors (+ 2D positions) and the pose token
    act_vl:  + the instruction's MiniLM token states, projected to the width, positional embedding 0
    act_vlg: + a gesture image (the two clicked points drawn on a canvas), encoded by its own
             ResNet like the live frame, with the same 2D positions
All tokens are concatenated; a self-attention encoder mixes them; k learned queries cross-attend
to the result (as in ACT); one shared linear layer turns each query into an action.
This is ACT without its CVAE (LeRobot's `use_vae=False`): one deterministic L1-trained chunk,
exactly DiVA's objective, so the comparison isolates what the policy is conditioned on.
"""
from __future__ import annotations

import torch
from torch import nn

from .base import PolicyBase
from .image_encoder import ImageEncoder
from .inputs import check_shape
from .settings import PolicyConfig
from .transformer import Stack


class ACT(PolicyBase):
    def __init__(self, config: PolicyConfig | dict | None = None):
        super().__init__()
        cfg = PolicyConfig.coerce(config if config is not None else PolicyConfig.from_profile("act_v"))
        if cfg.kind not in ("act_v", "act_vl", "act_vlg"):
            raise ValueError(f"ACT needs kind act_v, act_vl or act_vlg, got {cfg.kind!r}")
        self._setup_common(cfg)
        D = cfg.dim
        self.use_text = cfg.kind in ("act_vl", "act_vlg")
        self.use_gesture = cfg.kind == "act_vlg"
        self.image_encoder = ImageEncoder(cfg)
        self.pose_token = nn.Sequential(nn.Linear(cfg.state_dim, D), nn.GELU(), nn.Linear(D, D))
        self.pose_embed = nn.Parameter(torch.zeros(1, 1, D))
        if self.use_text:
            self.text_proj = nn.Linear(cfg.text_dim, D)        # positional embedding: zero
        if self.use_gesture:
            self.gesture_encoder = ImageEncoder(cfg)           # same family, its own weights
            self.gesture_embed = nn.Parameter(torch.zeros(1, 1, D))  # tells its tokens from the frame's
        self.encoder = Stack(cfg.enc_layers, D, cfg.heads, cfg.ffn, cross=False, dropout=cfg.dropout)
        self.queries = nn.Parameter(torch.randn(1, cfg.chunk, D) * 0.02)   # learned, as in ACT
        self.decoder = Stack(cfg.dec_layers, D, cfg.heads, cfg.ffn, cross=True, dropout=cfg.dropout)
        self.head = nn.Linear(D, cfg.action_dim)
        self._add_grasp_yaw_head(cfg)

    def forward(self, obs_image: torch.Tensor, ee_pose: torch.Tensor,
                text_tokens: torch.Tensor | None = None, text_mask: torch.Tensor | None = None,
                gesture_image: torch.Tensor | None = None, group: torch.Tensor | None = None) -> torch.Tensor:
        """-> (B, k, 7) normalised actions. text_tokens (B, L, 384) with text_mask (B, L), True = a
        real token (from ttlib.text.encode_tokens); gesture_image (B, 3, H, W). ``group`` (B,) marks
        samples of one episode (the same gesture image), whose gesture is then encoded once."""
        cfg = self.config
        self._check_obs(obs_image, ee_pose)
        B = obs_image.shape[0]
        pose = self.pose_token(self.pose_norm.normalize(ee_pose.float()))[:, None] + self.pose_embed
        parts = [self._note("pose token", pose),
                 self._note("obs features (+ 2D positions)", self.image_encoder(obs_image))]
        keep = [torch.ones(B, 1 + parts[1].shape[1], dtype=torch.bool, device=obs_image.device)]
        if self.use_text:
            if text_tokens is None or text_mask is None:
                raise ValueError(f"{cfg.kind} needs text_tokens (B, L, {cfg.text_dim}) and text_mask (B, L)")
            check_shape("text_tokens", text_tokens, (B, None, cfg.text_dim))
            check_shape("text_mask", text_mask, (B, text_tokens.shape[1]))
            parts.append(self._note("text tokens", self.text_proj(text_tokens.float())))
            keep.append(text_mask.bool())
        if self.use_gesture:
            if gesture_image is None:
                raise ValueError(f"{cfg.kind} needs gesture_image (B, 3, H, W)")
            check_shape("gesture_image", gesture_image, (B, 3, *cfg.image_hw))
            g = self.encode_once_per_group(self.gesture_encoder, gesture_image, group) + self.gesture_embed
            parts.append(self._note("gesture features (+ 2D positions)", g))
            keep.append(torch.ones(B, g.shape[1], dtype=torch.bool, device=g.device))
        tokens = self._note("encoder input", torch.cat(parts, dim=1))
        pad = ~torch.cat(keep, dim=1)                                   # True = ignore (text padding)
        memory = self._note("encoder output", self.encoder(tokens, pad_mask=pad))
        self._predict_grasp_yaw(memory, keep=~pad)
        q = self.queries.expand(B, -1, -1)
        out = self._note("decoder output", self.decoder(q, context=memory, context_pad_mask=pad))
        return self._note("actions (normalised)", self.head(out))

    def batch_inputs(self, batch: dict) -> tuple:
        return (batch["obs_image"], batch["ee_pose"], batch.get("text_tokens"),
                batch.get("text_mask"), batch.get("gesture_image"), batch.get("goal_group"))
