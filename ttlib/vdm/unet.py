"""The spatio-temporal UNet: SVD's video denoiser, small.

Input (B, T, 8, h, w): the noisy latents of T frames with the first frame's clean latent repeated
over the frames and stacked channel-wise (that is how SVD is told which scene to animate).
Output (B, T, 4, h, w). Inside, frames are folded into the batch (B*T images); every spatial layer
is followed by a temporal one and the two are blended by a learned alpha (see ``blocks``).

The network is three parts with skip connections between them, kept apart so that a ControlNet
(the gesture branch) can copy the encoder and the middle and add its own residuals:

* ``down``:  conv_in output -> down blocks, collecting every intermediate map as a skip
* ``middle``: res -> transformer -> res at the lowest resolution
* ``up``:    up blocks, each layer eating one skip (last in, first out), then conv_out

``forward(x, c_noise, context, time_ids, down_residuals=None, mid_residual=None)`` adds
``down_residuals[i]`` to skip i and ``mid_residual`` to the middle's output, as diffusers'
ControlNet does.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass

import torch
from torch import nn
from torch.nn import functional as F

from .attention import CrossAttentionOnly, SpatioTemporalTransformer
from .blocks import Downsample, SpatioTemporalResBlock, Upsample, group_norm, sinusoidal_embedding
from .locator import BlockLocator

LATENT_CHANNELS = 4


@dataclass
class UNetConfig:
    """Sizes of the video UNet. ``attention[i]``: transformer blocks at level i (level 0 is full
    latent resolution; keep it False on a CPU), or ``"cross"``: cross-attention to the context only
    (:class:`~ttlib.vdm.attention.CrossAttentionOnly`, cheap at any resolution). ``num_time_ids``:
    fps, motion bucket, noise aug."""
    channels: tuple = (64, 128, 128)
    layers_per_block: int = 1
    attention: tuple = (False, True, True)
    head_dim: int = 32
    context_dim: int = 384
    in_channels: int = 2 * LATENT_CHANNELS
    out_channels: int = LATENT_CHANNELS
    time_id_dim: int = 64        # sinusoidal size of each added time id
    num_time_ids: int = 3
    # The context's masked mean, through an MLP, added to the time embedding (as SDXL adds its
    # pooled text embedding): every res block at every resolution then hears the prompt, where
    # cross-attention reaches only the two attention levels. Its last layer starts at zero, so a
    # model loaded from one without it starts out the same. False: the checkpoints made before it existed.
    pooled_context: bool = False
    # A head on the last full-resolution features that points at the named block in the first
    # frame and at its goal in the last (``ttlib.vdm.locator``): a second task that
    # only the prompt can answer at high noise. Off: the checkpoints made before it existed.
    locator: bool = False

    def __post_init__(self):
        self.channels, self.attention = tuple(self.channels), tuple(self.attention)
        if len(self.channels) != len(self.attention):
            raise ValueError(f"channels {self.channels} and attention {self.attention} need one "
                             "entry per level")
        for c, a in zip(self.channels, self.attention):
            if a not in (True, False, "cross"):
                raise ValueError(f"attention entries are True, False or 'cross', got {a!r}")
            if a is True and c % self.head_dim:
                raise ValueError(f"a level with attention needs channels divisible by head_dim "
                                 f"{self.head_dim}, got {c}")
        if self.layers_per_block < 1:
            raise ValueError(f"layers_per_block must be >= 1, got {self.layers_per_block}")

    @property
    def emb_dim(self) -> int:
        return 4 * self.channels[0]

    @property
    def downsample_factor(self) -> int:
        return 2 ** (len(self.channels) - 1)

    def to_dict(self) -> dict:
        d = asdict(self)
        d["channels"], d["attention"] = list(self.channels), list(self.attention)
        for flag in ("pooled_context", "locator"):   # stored only when on, so older checkpoints'
            if not d[flag]:                           # settings still match
                del d[flag]
        return d

    @classmethod
    def from_profile(cls, name: str | None = None) -> "UNetConfig":
        """The UNet of a profile's ``vdm.unet`` section (``None``: the active profile)."""
        from ttlib.config import profile_dict

        u = profile_dict(name)["vdm"]["unet"]
        return cls(channels=u["channels"], layers_per_block=u["layers_per_block"],
                   attention=u["attention"], head_dim=u["head_dim"],
                   pooled_context=bool(u.get("pooled_context", False)),
                   locator=bool(u.get("locator", False)))


class TimeEmbedding(nn.Module):
    """c_noise (B,) and the added time ids (B, 3) -> one embedding (B, emb_dim), their sum.

    c_noise goes through sines and cosines and an MLP; each time id (fps, motion bucket id,
    noise-augmentation strength) is embedded sinusoidally on its own, the three are concatenated
    and go through a second MLP, added to the first (SVD's "added time ids").
    """

    def __init__(self, noise_dim: int, emb_dim: int, time_id_dim: int, num_time_ids: int):
        super().__init__()
        self.noise_dim, self.time_id_dim, self.num_time_ids = noise_dim, time_id_dim, num_time_ids
        self.noise_mlp = nn.Sequential(nn.Linear(noise_dim, emb_dim), nn.SiLU(), nn.Linear(emb_dim, emb_dim))
        self.ids_mlp = nn.Sequential(nn.Linear(num_time_ids * time_id_dim, emb_dim), nn.SiLU(),
                                     nn.Linear(emb_dim, emb_dim))

    def forward(self, c_noise: torch.Tensor, time_ids: torch.Tensor) -> torch.Tensor:
        b = time_ids.shape[0]
        noise = sinusoidal_embedding(c_noise, self.noise_dim, max_period=1000.0, min_period=0.25)
        ids = sinusoidal_embedding(time_ids.reshape(-1), self.time_id_dim).reshape(b, -1)
        dtype = self.noise_mlp[0].weight.dtype
        return self.noise_mlp(noise.to(dtype)) + self.ids_mlp(ids.to(dtype))


def attention_layers(attention, channels, n, head_dim, context_dim):
    """(attn, text_attn) of a level: ``n`` full transformers when ``attention`` is True, ``n``
    cross-attention-only layers when it is "cross" (kept under another name, so a checkpoint
    without them loads and they start at their zero init), else neither."""
    heads = channels // head_dim
    if attention == "cross":   # one head where head_dim does not divide (the laptop's 24 channels)
        heads = heads if channels % head_dim == 0 else 1
        return None, nn.ModuleList([CrossAttentionOnly(channels, heads, context_dim) for _ in range(n)])
    if attention:
        return nn.ModuleList([SpatioTemporalTransformer(channels, heads, context_dim)
                              for _ in range(n)]), None
    return None, None


class DownBlock(nn.Module):
    """``layers`` spatio-temporal res blocks (each with a transformer if ``attention``), then a
    downsample unless it is the last level. Returns the output and every map it made (the skips)."""

    def __init__(self, c_in, c_out, emb_dim, layers, attention, downsample, head_dim, context_dim):
        super().__init__()
        self.res = nn.ModuleList([SpatioTemporalResBlock(c_in if i == 0 else c_out, c_out, emb_dim)
                                  for i in range(layers)])
        self.attn, self.text_attn = attention_layers(attention, c_out, layers, head_dim, context_dim)
        self.down = Downsample(c_out) if downsample else None

    def forward(self, h, emb, context, mask, num_frames):
        skips, attn = [], self.attn or self.text_attn
        for i, res in enumerate(self.res):
            h = res(h, emb, num_frames)
            if attn is not None:
                h = attn[i](h, context, mask, num_frames)
            skips.append(h)
        if self.down is not None:
            h = self.down(h)
            skips.append(h)
        return h, skips


class MidBlock(nn.Module):
    """res -> transformer -> res at the lowest resolution (where attention is cheapest)."""

    def __init__(self, channels, emb_dim, head_dim, context_dim):
        super().__init__()
        self.res1 = SpatioTemporalResBlock(channels, channels, emb_dim)
        self.attn = SpatioTemporalTransformer(channels, channels // head_dim, context_dim)
        self.res2 = SpatioTemporalResBlock(channels, channels, emb_dim)

    def forward(self, h, emb, context, mask, num_frames):
        h = self.res1(h, emb, num_frames)
        h = self.attn(h, context, mask, num_frames)
        return self.res2(h, emb, num_frames)


class UpBlock(nn.Module):
    """``len(skip_channels)`` res blocks, each on [h, skip] concatenated (skips popped last first),
    each with a transformer if ``attention``; then an upsample unless it is the top level."""

    def __init__(self, c_in, c_out, skip_channels, emb_dim, attention, upsample, head_dim, context_dim):
        super().__init__()
        ins = [c_in] + [c_out] * (len(skip_channels) - 1)
        self.res = nn.ModuleList([SpatioTemporalResBlock(i + s, c_out, emb_dim)
                                  for i, s in zip(ins, skip_channels)])
        self.attn, self.text_attn = attention_layers(attention, c_out, len(skip_channels), head_dim,
                                                     context_dim)
        self.up = Upsample() if upsample else None

    def forward(self, h, skips, emb, context, mask, num_frames):
        attn = self.attn or self.text_attn
        for i, res in enumerate(self.res):
            h = res(torch.cat([h, skips.pop()], dim=1), emb, num_frames)
            if attn is not None:
                h = attn[i](h, context, mask, num_frames)
        if self.up is not None:
            h = self.up(h)
        return h


class VideoUNet(nn.Module):
    """SVD-style spatio-temporal UNet: (B, T, 8, h, w) -> (B, T, 4, h, w). See the module docstring."""

    def __init__(self, cfg: UNetConfig | None = None, **kwargs):
        super().__init__()
        cfg = cfg or UNetConfig(**kwargs)
        self.cfg = cfg
        ch, n = cfg.channels, cfg.layers_per_block
        self.time_embed = TimeEmbedding(ch[0], cfg.emb_dim, cfg.time_id_dim, cfg.num_time_ids)
        self.conv_in = nn.Conv2d(cfg.in_channels, ch[0], 3, padding=1)
        self.context_embed = None
        if cfg.pooled_context:
            self.context_embed = nn.Sequential(nn.Linear(cfg.context_dim, cfg.emb_dim), nn.SiLU(),
                                               nn.Linear(cfg.emb_dim, cfg.emb_dim))
            nn.init.zeros_(self.context_embed[2].weight)
            nn.init.zeros_(self.context_embed[2].bias)

        common = dict(emb_dim=cfg.emb_dim, head_dim=cfg.head_dim, context_dim=cfg.context_dim)
        self.down_blocks = nn.ModuleList()
        skip_ch, c_prev = [ch[0]], ch[0]
        for i, c in enumerate(ch):
            last = i == len(ch) - 1
            self.down_blocks.append(DownBlock(c_prev, c, layers=n, attention=cfg.attention[i],
                                              downsample=not last, **common))
            skip_ch += [c] * n + ([] if last else [c])
            c_prev = c
        self.skip_channels = tuple(skip_ch)       # one entry per skip, in the order they are made

        self.mid_block = MidBlock(ch[-1], **common)

        self.up_blocks = nn.ModuleList()
        remaining = list(skip_ch)
        for i in reversed(range(len(ch))):
            mine = [remaining.pop() for _ in range(n + 1)]
            self.up_blocks.append(UpBlock(c_prev, ch[i], mine, attention=cfg.attention[i],
                                          upsample=i > 0, **common))
            c_prev = ch[i]
        self.norm_out = group_norm(ch[0])
        self.conv_out = nn.Conv2d(ch[0], cfg.out_channels, 3, padding=1)
        # the locator's logits of the last forward pass, read by the training loss: the two points
        # (B, 2, h*w) and the track (B, T, h*w)
        self.locator = BlockLocator(ch[0]) if cfg.locator else None
        self.last_locator = self.last_track = None

    # -- the three parts ------------------------------------------------------------------------
    def embed(self, c_noise, time_ids, batch: int, num_frames: int, context=None,
              context_mask=None) -> torch.Tensor:
        """The time embedding, one row per folded frame (B*T, emb_dim); with ``pooled_context``
        the context's mean over its real tokens is embedded and added."""
        c_noise = torch.as_tensor(c_noise, dtype=torch.float32, device=time_ids.device).reshape(-1)
        if c_noise.numel() == 1:
            c_noise = c_noise.expand(batch)
        emb = self.time_embed(c_noise, time_ids)
        if self.context_embed is not None and context is not None:
            w = (torch.ones(context.shape[:2], device=context.device) if context_mask is None
                 else context_mask.to(context.device).float())
            pooled = (context * w[..., None]).sum(1) / w.sum(1, keepdim=True).clamp(min=1.0)
            emb = emb + self.context_embed(pooled.to(emb.dtype))
        return emb.repeat_interleave(num_frames, 0)

    def down(self, h, emb, context, mask, num_frames):
        """conv_in's output (B*T, C0, h, w) -> (lowest map, list of skips, conv_in's map first)."""
        skips = [h]
        for block in self.down_blocks:
            h, s = block(h, emb, context, mask, num_frames)
            skips += s
        return h, skips

    def middle(self, h, emb, context, mask, num_frames):
        return self.mid_block(h, emb, context, mask, num_frames)

    def up(self, h, skips, emb, context, mask, num_frames):
        skips = list(skips)
        for block in self.up_blocks:
            h = block(h, skips, emb, context, mask, num_frames)
        if self.locator is not None:
            self.last_locator, self.last_track = self.locator(h, num_frames)
        return self.conv_out(F.silu(self.norm_out(h)))

    # -- the whole network ----------------------------------------------------------------------
    def forward(self, x: torch.Tensor, c_noise, context: torch.Tensor, time_ids: torch.Tensor,
                down_residuals: list | None = None, mid_residual: torch.Tensor | None = None,
                context_mask: torch.Tensor | None = None) -> torch.Tensor:
        """x (B, T, 8, h, w); c_noise (B,) or a number; context (B, L, 384); time_ids (B, 3);
        down_residuals: one (B*T, C, h', w') per skip (``len(self.skip_channels)``), added to the
        skips; mid_residual: added to the middle's output; context_mask (B, L) bool, True = real."""
        self._check_inputs(x, context, time_ids)
        b, t = x.shape[:2]
        emb = self.embed(c_noise, time_ids, b, t, context, context_mask)
        h = self.conv_in(x.reshape(b * t, *x.shape[2:]))
        h, skips = self.down(h, emb, context, context_mask, t)
        if down_residuals is not None:
            if len(down_residuals) != len(skips):
                raise ValueError(f"down_residuals needs {len(skips)} tensors (one per skip), got "
                                 f"{len(down_residuals)}")
            skips = [s + r for s, r in zip(skips, down_residuals)]
        h = self.middle(h, emb, context, context_mask, t)
        if mid_residual is not None:
            h = h + mid_residual
        out = self.up(h, skips, emb, context, context_mask, t)
        return out.reshape(b, t, *out.shape[1:])

    def _check_inputs(self, x, context, time_ids):
        cfg = self.cfg
        if x.ndim != 5 or x.shape[2] != cfg.in_channels:
            raise ValueError(f"x must be (B, T, {cfg.in_channels}, h, w) (noisy latents and the "
                             f"first-frame latent stacked on channels), got {tuple(x.shape)}")
        f = cfg.downsample_factor
        if x.shape[-2] % f or x.shape[-1] % f:
            raise ValueError(f"latent height and width must be divisible by {f} "
                             f"({len(cfg.channels) - 1} downsamples), got {tuple(x.shape[-2:])}")
        if context.ndim != 3 or context.shape[0] != x.shape[0] or context.shape[2] != cfg.context_dim:
            raise ValueError(f"context must be (B={x.shape[0]}, L, {cfg.context_dim}), got "
                             f"{tuple(context.shape)}")
        if time_ids.shape != (x.shape[0], cfg.num_time_ids):
            raise ValueError(f"time_ids must be (B={x.shape[0]}, {cfg.num_time_ids}) (fps, motion "
                             f"bucket id, noise augmentation), got {tuple(time_ids.shape)}")


def concat_first_frame(noisy: torch.Tensor, first_latent: torch.Tensor) -> torch.Tensor:
    """(B, T, 4, h, w) noisy latents + (B, 4, h, w) first-frame latent -> (B, T, 8, h, w)."""
    if first_latent.ndim != 4 or first_latent.shape[0] != noisy.shape[0] or \
            first_latent.shape[1:] != noisy.shape[2:]:
        raise ValueError(f"first_latent must be (B, {noisy.shape[2]}, {noisy.shape[3]}, "
                         f"{noisy.shape[4]}) to match noisy {tuple(noisy.shape)}, got "
                         f"{tuple(first_latent.shape)}")
    rep = first_latent[:, None].expand(-1, noisy.shape[1], -1, -1, -1)
    return torch.cat([noisy, rep.to(noisy.dtype)], dim=2)


class FirstFrameUNet(nn.Module):
    """The raw network F for :class:`ttlib.diffusion.precond.Precond`: F(x_in, c_noise, **cond).

    Precond scales only the noisy latents (c_in * x); the first-frame latent is conditioning and
    joins afterwards, unscaled. ``cond``: first_latent (B, 4, h, w), context, time_ids, and
    optionally context_mask, down_residuals, mid_residual.
    """

    def __init__(self, unet: VideoUNet):
        super().__init__()
        self.unet = unet

    def forward(self, x_in, c_noise, first_latent, context, time_ids, context_mask=None,
                down_residuals=None, mid_residual=None):
        return self.unet(concat_first_frame(x_in, first_latent), c_noise, context, time_ids,
                         down_residuals=down_residuals, mid_residual=mid_residual,
                         context_mask=context_mask)


def count_parameters(model: nn.Module, trainable_only: bool = False) -> int:
    return sum(p.numel() for p in model.parameters() if p.requires_grad or not trainable_only)


@torch.no_grad()
def describe_shapes(model: VideoUNet, batch: int = 1, num_frames: int = 8, latent_hw=(16, 24),
                    context_len: int = 25) -> list[tuple[str, tuple]]:
    """(module name, output shape) for every part of the UNet, in the order data flows through
    it, from one forward pass on zeros: the notebook's anatomy table."""
    cfg = model.cfg
    rows, hooks = [], []

    def hook(name):
        def fn(_module, _inp, out):
            t = out[0] if isinstance(out, tuple) else out
            rows.append((name, tuple(t.shape)))
        return fn

    parts = [("time_embed", model.time_embed), ("conv_in", model.conv_in)]
    parts += [(f"down_blocks.{i}", b) for i, b in enumerate(model.down_blocks)]
    parts += [("mid_block", model.mid_block)]
    parts += [(f"up_blocks.{i}", b) for i, b in enumerate(model.up_blocks)]
    parts += [("conv_out", model.conv_out)]
    for name, m in parts:
        hooks.append(m.register_forward_hook(hook(name)))
    was_training = model.training
    model.eval()
    try:
        x = torch.zeros(batch, num_frames, cfg.in_channels, *latent_hw)
        ctx = torch.zeros(batch, context_len, cfg.context_dim)
        model(x, torch.zeros(batch), ctx, torch.zeros(batch, cfg.num_time_ids))
    finally:
        for h in hooks:
            h.remove()
        model.train(was_training)
    rows.append(("output (B, T, C, h, w)", (batch, num_frames, cfg.out_channels, *latent_hw)))
    return rows
