"""DiVA (Diffusion Video to Action): the live frame, the gripper pose and N frames of a video plan
-> the next k actions.

    obs image ──ResNet──> 96 features ──TokenLearner──> 16 obs tokens ─┐
    ee pose ──MLP──> 1 pose token ─────────────────────────────────────┴─> O (17 tokens)
    N goal frames ──ResNet──> 96 features each (+ temporal encoding) ──TokenLearner──> G (N x 16)
    encoder: O self-attends and cross-attends to G          (4 layers in the paper)
    decoder: k fixed sinusoidal queries self-attend and cross-attend to the encoder's output (7)
    one small MLP per query -> a 7D action; trained with L1 on normalised actions.

The goal frames do not change during a rollout, so `encode_goals` can be run once per plan and its
tokens passed back in (`goal_tokens=`): each chunk query then only encodes the live frame.
"""
from __future__ import annotations

import torch
from torch import nn

from .base import PolicyBase
from .image_encoder import ImageEncoder
from .inputs import check_shape
from .positions import sinusoidal_1d
from .settings import PolicyConfig
from .tokenlearner import TokenLearner
from .transformer import Stack


class ChunkHeads(nn.Module):
    """One two-layer MLP per output token: token i of the decoder becomes action i of the chunk."""

    def __init__(self, k: int, dim: int, out: int):
        super().__init__()
        self.heads = nn.ModuleList(
            nn.Sequential(nn.Linear(dim, dim), nn.GELU(), nn.Linear(dim, out)) for _ in range(k))

    def forward(self, tokens: torch.Tensor) -> torch.Tensor:        # [B, k, dim] -> [B, k, out]
        return torch.stack([head(tokens[:, i]) for i, head in enumerate(self.heads)], dim=1)


class DiVA(PolicyBase):
    def __init__(self, config: PolicyConfig | dict | None = None):
        super().__init__()
        cfg = PolicyConfig.coerce(config)
        self._setup_common(cfg)
        D = cfg.dim
        self.image_encoder = ImageEncoder(cfg)                  # shared by observation and goals
        # Two TokenLearners: what to look at in the live frame and in a goal frame differs.
        self.obs_tokens = TokenLearner(D, cfg.tokens, cfg.token_hidden)
        self.goal_tokens = TokenLearner(D, cfg.tokens, cfg.token_hidden)
        self.register_buffer("goal_time", sinusoidal_1d(cfg.num_goals, D), persistent=False)
        self.pose_token = nn.Sequential(nn.Linear(cfg.state_dim, D), nn.GELU(), nn.Linear(D, D))
        # A learned embedding per encoder slot (16 obs tokens + pose), so slots are told apart.
        self.slot_embed = nn.Parameter(torch.zeros(1, cfg.tokens + 1, D))
        self.encoder = Stack(cfg.enc_layers, D, cfg.heads, cfg.ffn, cross=True, dropout=cfg.dropout)
        self.register_buffer("queries", sinusoidal_1d(cfg.chunk, D), persistent=False)
        self.decoder = Stack(cfg.dec_layers, D, cfg.heads, cfg.ffn, cross=True, dropout=cfg.dropout)
        self.heads = ChunkHeads(cfg.chunk, D, cfg.action_dim)
        self._add_grasp_yaw_head(cfg)
        self.last_attention: dict = {}                          # TokenLearner maps, for plotting

    # -- the two halves ---------------------------------------------------------------------
    def encode_goals(self, goal_frames: torch.Tensor) -> torch.Tensor:
        """(B, N, 3, H, W) goal frames -> goal tokens G (B, N*16, dim). Run once per plan."""
        cfg = self.config
        self._check_goals(goal_frames)
        B, N = goal_frames.shape[:2]
        feats = self._note("goal features (B*N frames)", self.image_encoder(goal_frames.flatten(0, 1)))
        feats = feats.view(B, N, *feats.shape[1:]) + self.goal_time[None, :, None, :]  # when in the plan
        self._note("goal features + temporal encoding", feats)
        tokens, attn = self.goal_tokens(feats.flatten(0, 1))
        self.last_attention["goals"] = attn.detach().view(B, N, *attn.shape[1:])
        return self._note("goal tokens G", tokens.reshape(B, N * cfg.tokens, cfg.dim))

    def _check_goals(self, goal_frames: torch.Tensor) -> None:
        N, (H, W) = self.config.num_goals, self.config.image_hw
        check_shape("goal_frames", goal_frames, (None, N, 3, H, W),
                    f" (N = {N} goal frames; pick them with ttlib.policy.goals)")

    def forward(self, obs_image: torch.Tensor, ee_pose: torch.Tensor,
                goal_frames: torch.Tensor | None = None, goal_tokens: torch.Tensor | None = None,
                goal_group: torch.Tensor | None = None) -> torch.Tensor:
        """-> (B, k, 7) normalised actions. Give goal_frames, or goal_tokens from encode_goals.

        ``goal_group`` (B,) marks samples that share one plan (the same goal frames): each plan is
        then encoded once and its tokens shared, which is what makes training affordable on a CPU.
        """
        self._check_obs(obs_image, ee_pose)
        B = obs_image.shape[0]
        if goal_tokens is None:
            if goal_frames is None:
                raise ValueError("DiVA needs the plan: pass goal_frames (B, N, 3, H, W) or goal_tokens")
            self._check_goals(goal_frames)
            if goal_frames.shape[0] != B:
                raise ValueError(f"goal_frames has batch {goal_frames.shape[0]} but obs_image has {B}")
            goal_tokens = self.encode_once_per_group(self.encode_goals, goal_frames, goal_group)
        n_goal_tokens = self.config.num_goals * self.config.tokens
        check_shape("goal_tokens", goal_tokens, (B, n_goal_tokens, self.config.dim))

        obs_feats = self._note("obs features", self.image_encoder(obs_image))
        obs_tok, attn = self.obs_tokens(obs_feats)
        self.last_attention["obs"] = attn.detach()
        self._note("obs tokens", obs_tok)
        pose = self._note("pose token", self.pose_token(self.pose_norm.normalize(ee_pose.float()))[:, None])
        O = self._note("O = obs tokens + pose token", torch.cat([obs_tok, pose], dim=1) + self.slot_embed)
        memory = self._note("encoder output", self.encoder(O, context=goal_tokens))
        self._predict_grasp_yaw(memory)
        q = self._note("decoder queries", self.queries.expand(B, -1, -1))
        out = self._note("decoder output", self.decoder(q, context=memory))
        return self._note("actions (normalised)", self.heads(out))

    def batch_inputs(self, batch: dict) -> tuple:
        return batch["obs_image"], batch["ee_pose"], batch["goal_frames"], None, batch.get("goal_group")
