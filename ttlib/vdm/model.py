"""The whole video model as one module: the conditioner, the preconditioned UNet, and its settings.

    context, mask = conditioner(first_frames, prompts)        (B, L+1, 384): text tokens ; image token
    D(x; sigma)   = c_skip x + c_out F(c_in x, c_noise, first_latent, context, time_ids)

The EDM variant is SVD's (notebook 01's terms): v-scalings, which fix sigma_data = 1 because the
autoencoder's ``scale_factor`` gives the latents unit variance, c_noise = ln(sigma) / 4 as EDM's,
and log-normal training sigmas with SVD_Xtend's P_mean = 0.7, P_std = 1.6: a video is more
redundant than an image, so more of the training goes to high noise, where the motion is decided.

What is diffused (``target``): "latents", SVD's choice and the profiles', is the clip's latents
themselves. "residual" is the clip's latents minus its first frame's latent, x - z_0, with z_0 added
back after sampling: where nothing moves the target is zero, so a static scene is exact by
construction. Its std on the demonstrations' clips is 0.95 (the arm covers a fifth of the frame), so
sigma_data = 1 holds for both. Measured (results/vdm_residual.json): residual stage 0,
V and V+L (600 + 3,000 steps) fell short of the latent models (600 + 6,000) on PSNR, SSIM, TTFD and
alignment; the static scene was not what limited them.

The autoencoder is not part of this module: it is trained first and frozen, and its latents are the
model's data (see ``clips``). ``VideoModel.settings`` records everything a checkpoint must agree on.
"""
from __future__ import annotations

import math

import torch
from torch import nn

from ttlib.diffusion.precond import Precond

from .conditioning import VideoConditioner, apply_dropout, conditioning_dropout
from .time_ids import make_time_ids
from .unet import FirstFrameUNet, UNetConfig, VideoUNet

TARGETS = ("residual", "latents")
P_MEAN, P_STD = 0.7, 1.6        # SVD_Xtend's training noise distribution (ln sigma ~ N(0.7, 1.6^2))


class VideoModel(nn.Module):
    def __init__(self, unet: UNetConfig | dict | None = None, image_hw=(64, 96), mode: str = "VL",
                 text_len: int = 24, image_width=(32, 64, 128), num_frames: int = 8, fps: int = 7,
                 motion_bucket_id: int = 200, noise_aug_strength: float = 0.1,
                 target: str = "latents"):
        super().__init__()
        if target not in TARGETS:
            raise ValueError(f"target must be one of {TARGETS}, got {target!r}")
        ucfg = unet if isinstance(unet, UNetConfig) else UNetConfig(**(unet or {}))
        self.settings = {"unet": ucfg.to_dict(), "image_hw": list(image_hw), "mode": mode,
                         "text_len": int(text_len), "image_width": list(image_width),
                         "num_frames": int(num_frames), "fps": fps, "motion_bucket_id": motion_bucket_id,
                         "noise_aug_strength": noise_aug_strength}
        if target != "latents":   # stored only when not SVD's, so older checkpoints' settings still match
            self.settings["target"] = target
        self.conditioner = VideoConditioner(image_hw, mode, text_len, tuple(image_width))
        self.denoiser = Precond(FirstFrameUNet(VideoUNet(ucfg)), sigma_data=1.0, scaling="v")

    @classmethod
    def from_settings(cls, s: dict) -> "VideoModel":
        return cls(unet=s["unet"], image_hw=s["image_hw"], mode=s["mode"], text_len=s["text_len"],
                   image_width=s["image_width"], num_frames=s["num_frames"], fps=s["fps"],
                   motion_bucket_id=s["motion_bucket_id"], noise_aug_strength=s["noise_aug_strength"],
                   target=s.get("target", "latents"))

    @classmethod
    def from_profile(cls, mode: str | None = None, name: str | None = None,
                     unet: dict | None = None) -> "VideoModel":
        """The profile's video model; ``unet``: UNetConfig fields that replace the profile's."""
        from ttlib.config import profile_dict

        p = profile_dict(name)
        v = p["vdm"]
        ucfg = UNetConfig.from_profile(name)
        if unet:
            ucfg = UNetConfig(**{**ucfg.to_dict(), **unet})
        return cls(unet=ucfg, image_hw=p["sim"]["image_hw"],
                   mode=mode or v["mode"], text_len=v["text_len"], image_width=v["image_encoder_width"],
                   num_frames=v["frames"], fps=v["fps"], motion_bucket_id=v["motion_bucket_id"],
                   noise_aug_strength=v["noise_aug_strength"], target=v.get("target", "latents"))

    @property
    def mode(self) -> str:
        return self.settings["mode"]

    @property
    def target(self) -> str:
        return self.settings.get("target", "latents")

    def to_target(self, latents: torch.Tensor) -> torch.Tensor:
        """Clip latents (B, T, 4, h, w) -> what is diffused: themselves, or minus their frame 0."""
        return latents - latents[:, :1] if self.target == "residual" else latents

    def from_target(self, x: torch.Tensor, first_latent_clean: torch.Tensor) -> torch.Tensor:
        """A sample of the target -> clip latents; first_latent_clean (B, 4, h, w): the first frame
        encoded without noise augmentation (the clip's frame 0 in training)."""
        return x + first_latent_clean[:, None] if self.target == "residual" else x

    def time_ids(self, batch: int) -> torch.Tensor:
        s = self.settings
        return make_time_ids(batch, s["fps"], s["motion_bucket_id"], s["noise_aug_strength"],
                             device=next(self.parameters()).device)

    def context(self, first_frames, prompts=None):
        """(context, mask) for a batch; prompts are ignored by a vision-only ('V') model."""
        return self.conditioner(first_frames, prompts if self.mode == "VL" else None)

    def denoise(self, x, sigma, first_latent, context, mask):
        """D(x; sigma) for noisy latents x (B, T, 4, h, w)."""
        return self.denoiser(x, sigma, first_latent=first_latent, context=context,
                             time_ids=self.time_ids(x.shape[0]), context_mask=mask)

    def forward(self, x, sigma, first_frames, first_latent, prompts=None):
        context, mask = self.context(first_frames, prompts)
        return self.denoise(x, sigma, first_latent, context, mask)


def motion_weights(latents: torch.Tensor, strength: float) -> torch.Tensor:
    """Per-cell loss weights (B, T, 1, h, w) that favour where a clip changes from its first frame.

    w = 1 + strength * |z_t - z_0| (mean over latent channels), scaled to mean 1 in each clip, so
    the loss keeps its size and only its spread over the clip changes. Why: the moved block is 1-2
    latent cells of 16 x 24 while the arm covers a fifth of the frame, so with every cell weighted
    alike, moving the wrong block costs the loss almost nothing (notes/LOG.md). In
    the last frames the arm is home and the moved block is all that differs. strength 0: all ones.
    """
    if latents.dim() != 5:
        raise ValueError(f"latents must be (B, T, C, h, w), got {tuple(latents.shape)}")
    if strength < 0:
        raise ValueError(f"motion weight strength must be >= 0, got {strength}")
    change = (latents - latents[:, :1]).abs().mean(dim=2, keepdim=True)      # (B, T, 1, h, w)
    w = 1.0 + float(strength) * change
    return w / w.mean(dim=(1, 2, 3, 4), keepdim=True)


BLOCK_SIGMA_CELLS = 1.0   # a block's bump in the block weights: a block is ~2 x 2 latent cells


def block_weights(track: torch.Tensor, image_hw, latent_hw, strength: float,
                  sigma: float = BLOCK_SIGMA_CELLS, emphasis: torch.Tensor | None = None) -> torch.Tensor:
    """Per-cell loss weights (B, T, 1, h, w) that favour blocks: where each is in each frame and
    where it started (the hole it leaves), from ``track``: (B, T, 2) pixels of the named block, or
    (B, T, N, 2) of N blocks (the batch's ``blocks``: every block of the scene).

    w = 1 + strength * max over the blocks of max(bump(track_t), bump(track_0)), each bump a
    Gaussian of ``sigma`` cells with peak 1, scaled to mean 1 in each clip as :func:`motion_weights`.
    Why: the judge's most broken rule is "no new blob of the picked colour": the plans
    choose the block but draw it faintly. Motion weights spread their extra weight over the arm too,
    a fifth of the frame; these put it on the blocks' 2 x 2 cells alone (with every block, also on
    the ones that must stay). strength 0: all ones.

    emphasis: (B, N) factors, one a block, that scale its bump (:func:`contrast_emphasis`).
    """
    if track.ndim == 3 and track.shape[-1] == 2:
        track = track[:, :, None]
    if track.ndim != 4 or track.shape[-1] != 2:
        raise ValueError(f"track must be (B, T, 2) or (B, T, N, 2) pixels (x, y), got {tuple(track.shape)}")
    if strength < 0:
        raise ValueError(f"block weight strength must be >= 0, got {strength}")
    from .locator import cell_bumps

    bumps = cell_bumps(track, image_hw, latent_hw, sigma)                   # (B, T, N, h, w)
    if emphasis is not None:
        want = (bumps.shape[0], bumps.shape[2])
        if tuple(emphasis.shape) != want:
            raise ValueError(f"emphasis must be (B, N) = {want}, one factor a block, got "
                             f"{tuple(emphasis.shape)}")
        bumps = bumps * emphasis[:, None, :, None, None].to(bumps)
    here = bumps.amax(dim=2)                                                  # (B, T, h, w)
    start = here[:, :1]                                                       # frame 0: the starts
    wts = 1.0 + float(strength) * torch.maximum(here, start)[:, :, None]
    return wts / wts.mean(dim=(1, 2, 3, 4), keepdim=True)


CONTRAST_BOOST_MAX = 4.0   # no block's bump weighs more than 4 times as much as before


def block_contrasts(first_latent: torch.Tensor, starts: torch.Tensor, image_hw) -> torch.Tensor:
    """How far each block lies from the table in latent space, (B, N): the largest
    || z_0(cell) - z_table || over the cells within one of its start, z_table the median cell of
    frame 0 (which is mostly table). first_latent: (B, C, h, w) clean latents of frame 0;
    starts: (B, N, 2) pixels (x, y) of the blocks."""
    if first_latent.dim() != 4 or starts.dim() != 3 or starts.shape[-1] != 2:
        raise ValueError(f"first_latent must be (B, C, h, w) and starts (B, N, 2), got "
                         f"{tuple(first_latent.shape)} and {tuple(starts.shape)}")
    from .locator import cell_bumps

    z = first_latent.float()
    table = z.flatten(2).median(dim=-1).values[:, :, None, None]              # (B, C, 1, 1)
    away = (z - table).norm(dim=1)                                            # (B, h, w)
    near = cell_bumps(starts, image_hw, z.shape[-2:], 1.0) > math.exp(-0.5)   # within one cell
    return (away[:, None] * near).flatten(2).amax(-1).clamp(min=1e-3)


def contrast_emphasis(first_latent: torch.Tensor, starts: torch.Tensor, image_hw,
                      max_boost: float = CONTRAST_BOOST_MAX) -> torch.Tensor:
    """Per-block factors (B, N) that make every block cost the loss alike, however faint it is.

    A block drawn wrong costs the squared error about c_n^2, c_n its :func:`block_contrasts`, so
    its factor is (mean_n c_n / c_n)^2, clipped to [1, max_boost]: the faint blocks gain, the bright
    ones keep the weight they had.
    Why: of the shipped model's plans on 128 validation scenes, 6 of 24 aligned when the
    named block was grey and 79 of 104 otherwise; a grey block lies about half as far from the table
    in latent space as the other colours (:func:`block_contrasts`, averaged per colour), so drawing it faintly cost
    the loss about a quarter of what it costs for a blue one. Alone it moved one plan in 64;
    with the faint clips drawn more often as well (``ClipDataset.faint_pick_weights``) grey went from
    0 of 11 to 8 of 11 (the faint-blocks phase of the laptop profile's ``vdm.stage1_locate``). Arguments as :func:`block_contrasts`.
    """
    if max_boost < 1:
        raise ValueError(f"max_boost must be >= 1, got {max_boost}")
    contrast = block_contrasts(first_latent, starts, image_hw)
    factor = (contrast.mean(dim=1, keepdim=True) / contrast) ** 2
    return factor.clamp(1.0, max_boost)


def end_weights(latents: torch.Tensor, strength: float) -> torch.Tensor:
    """Per-frame loss weights (B, T, 1, 1, 1) that grow along the clip: w_t = 1 + strength * t / (T - 1),
    scaled to mean 1 over the frames, so the last frame weighs 1 + strength times the first.

    Why: what a plan is for is where it ends: the picked block on its goal, the others
    where they were. Every rule the judge found broken in the block-weighted plans is about the last
    frame (another block gone from its start, the block off its goal, no blob of its colour), while
    frame 0 is given and the middle frames are mostly the arm. strength 0: all ones.
    """
    if latents.dim() != 5:
        raise ValueError(f"latents must be (B, T, C, h, w), got {tuple(latents.shape)}")
    if strength < 0:
        raise ValueError(f"end weight strength must be >= 0, got {strength}")
    b, t = latents.shape[:2]
    ramp = torch.linspace(0.0, 1.0, t, device=latents.device)      # one frame: [0], weight 1
    w = (1.0 + float(strength) * ramp).view(1, t, 1, 1, 1).expand(b, t, 1, 1, 1)
    return w / w.mean(dim=1, keepdim=True)


def _times(cells, more: torch.Tensor) -> torch.Tensor:
    """Two sets of loss weights together (``cells`` None: only ``more``): their product, scaled back
    to mean 1 in each clip."""
    both = more if cells is None else cells * more
    return both / both.mean(dim=(1, 2, 3, 4), keepdim=True)


def cell_weights(batch: dict, x0: torch.Tensor, motion_weight: float = 0.0, block_weight: float = 0.0,
                 block_weight_all: bool = False, end_weight: float = 0.0,
                 block_contrast: bool = False) -> torch.Tensor | None:
    """The per-cell loss weights of a batch (B, T, 1, h, w), or None where every weight is off: the
    motion weights (:func:`motion_weights`, on the batch's latents), times the block weights on the
    named block or on every block (:func:`block_weights`, with ``block_contrast`` each block's bump
    scaled by :func:`contrast_emphasis`), times the end weights (:func:`end_weights`), scaled back
    to mean 1. x0: what is diffused (its latent size and device)."""
    cells = motion_weights(batch["latents"].float(), motion_weight) if motion_weight else None
    if block_weight:
        key = "blocks" if block_weight_all else "track"
        if key not in batch:
            raise ValueError(f"block_weight > 0 needs clips with their {key} (ClipDataset(points=True))")
        if block_contrast and not block_weight_all:
            raise ValueError("block_contrast weighs each block against the scene's others: it needs "
                             "block_weight_all")
        image_hw = batch["first_frames"].shape[-2:]
        emphasis = (contrast_emphasis(batch["latents"][:, 0], batch[key][:, 0], image_hw)
                    if block_contrast else None)
        on_blocks = block_weights(batch[key], image_hw, x0.shape[-2:], block_weight,
                                  emphasis=emphasis).to(x0.device)
        cells = _times(cells, on_blocks)
    if end_weight:
        cells = _times(cells, end_weights(x0, end_weight))
    return cells


LOCATOR_SIGMAS = (20.0, 80.0)   # the locator's clips: noise at which the frames say nothing


def locator_sigmas(sigmas: torch.Tensor, k: int) -> torch.Tensor:
    """The batch's sigmas with its last k clips redrawn log-uniform in LOCATOR_SIGMAS (in place)."""
    if k:
        lo, hi = (math.log(v) for v in LOCATOR_SIGMAS)
        sigmas[-k:] = torch.exp(lo + (hi - lo) * torch.rand(k, device=sigmas.device))
    return sigmas


def dropout_but_locator(context, mask, first_latent, cond_dropout: float, k: int):
    """Conditioning dropout on a batch whose last k clips are the locator's (never dropped).
    Returns (context, mask, first_latent, keep): keep (B,) bool, the clips the locator's losses
    read: its own k, or (k = 0) every clip that kept its conditioning."""
    b = first_latent.shape[0]
    keep = torch.arange(b) >= b - k if k else torch.ones(b, dtype=torch.bool)
    if cond_dropout:
        drop_ctx, drop_lat = conditioning_dropout(b, cond_dropout)
        drop_ctx[b - k:], drop_lat[b - k:] = False, False
        context, mask, first_latent = apply_dropout(context, mask, first_latent, drop_ctx, drop_lat)
        if not k:
            keep = ~(drop_ctx | drop_lat)
    return context, mask, first_latent, keep


def locator_terms(unet, batch: dict, latent_hw, keep, locator_weight: float = 0.0,
                  track_weight: float = 0.0) -> tuple[torch.Tensor, dict]:
    """The locator's two losses after a forward pass of ``unet`` (``ttlib.vdm.locator``): its two
    points against the batch's ``points`` and its track against the batch's ``track``, each times
    its weight, on the clips ``keep`` (B,) bool. Returns (their weighted sum, their values)."""
    from .locator import locator_loss, point_maps

    total, info = torch.zeros(()), {}
    for w, key, name in ((locator_weight, "points", "locator"), (track_weight, "track", "track")):
        if not w:
            continue
        if unet.locator is None or key not in batch:
            raise ValueError(f"{name}_weight > 0 needs a UNet with locator=True and clips with their "
                             f"{key} (ClipDataset(points=True))")
        targets = point_maps(batch[key], batch["first_frames"].shape[-2:], latent_hw)
        logits = unet.last_locator if key == "points" else unet.last_track
        part = locator_loss(logits, targets.to(logits.device), keep)
        total = total.to(part.device) + float(w) * part
        info[f"{name}_loss"] = float(part.detach())
    return total, info


def video_loss(model, batch: dict, cond_dropout: float = 0.1, motion_weight: float = 0.0,
               locator_weight: float = 0.0, locator_clips: int = 0,
               locator_diffuse: bool = False, track_weight: float = 0.0,
               block_weight: float = 0.0, block_weight_all: bool = False,
               end_weight: float = 0.0, block_contrast: bool = False) -> tuple[torch.Tensor, dict]:
    """The EDM loss of one batch of clips (``ClipDataset.sample``), with conditioning dropout.

    weight 1 / c_out^2 per clip, sigmas ln-normal(P_MEAN, P_STD); the dropped clips lose the context
    and/or the first-frame latent exactly as the unconditional branch of guidance does at sampling.
    motion_weight > 0 weights each latent cell by :func:`motion_weights` (0: every cell alike, as SVD).
    locator_weight > 0 adds that times the locator's loss (``ttlib.vdm.locator``; the UNet needs
    ``locator=True`` and the batch its ``points``). With ``locator_clips`` = k > 0 the batch's last
    k clips are the locator's alone: noised at sigma log-uniform in LOCATOR_SIGMAS, where only the
    prompt and the first frame can say where the named block is (at SVD's training sigmas the noisy
    frames give it away: a head trained on them measured at chance at sigma 80), never
    dropped, left out of the diffusion loss so that its noise distribution stays SVD's, unless
    ``locator_diffuse``: then they count in it too, more training at the noise where the block is
    chosen. With k = 0 the locator's loss covers every clip that kept its conditioning.
    track_weight > 0 adds that times the track's loss, on the same clips: the locator's pick map on
    every frame against where the named block is in that frame (the batch's ``track``).
    block_weight > 0 weights each latent cell by :func:`block_weights` on the named block (the
    batch's ``track``), or with ``block_weight_all`` on every block of the scene (its ``blocks``),
    times the motion weights when both are on, scaled back to mean 1. ``block_contrast`` (with
    ``block_weight_all``) scales each block's bump by :func:`contrast_emphasis`: faint blocks more.
    end_weight > 0 weights each frame by :func:`end_weights` (the last frame most), times the rest.
    Random draws come from torch's global generator, which ``ttlib.train.fit`` seeds every step.
    """
    from ttlib.diffusion.noise import sample_log_normal_sigmas
    from ttlib.diffusion.precond import edm_loss

    net = getattr(model, "module", model)
    x0 = net.to_target(batch["latents"].float())
    b = x0.shape[0]
    k = int(locator_clips) if (locator_weight or track_weight) else 0
    if not 0 <= k < b:
        raise ValueError(f"locator_clips must be in [0, {b}) for a batch of {b} clips, got {locator_clips}")
    sigmas = sample_log_normal_sigmas(b, P_MEAN, P_STD, device=x0.device)
    locator_sigmas(sigmas, k)
    context, mask = net.context(batch["first_frames"], batch["prompts"])
    context, mask, first_latent, keep = dropout_but_locator(context, mask, batch["first_latent"].float(),
                                                            cond_dropout, k)
    cells = cell_weights(batch, x0, motion_weight, block_weight, block_weight_all, end_weight, block_contrast)
    weight = net.denoiser.loss_weight
    if k and not locator_diffuse:   # the locator's clips count nothing in the diffusion loss
        in_diffusion = (torch.arange(b, device=x0.device) < b - k).float() * b / (b - k)
        weight = net.denoiser.loss_weight(sigmas) * in_diffusion
    loss = edm_loss(lambda x, sigma: net.denoise(x, sigma, first_latent, context, mask), x0, sigmas,
                    weight=weight, element_weight=cells)
    extra, info = locator_terms(net.denoiser.net.unet, batch, x0.shape[-2:], keep, locator_weight, track_weight)
    info["sigma_median"] = float(sigmas.median())
    loss = loss + extra
    return loss, info
