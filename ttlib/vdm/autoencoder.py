"""A small KL autoencoder: 64 x 96 frames <-> 4 x 16 x 24 latents, where the video model works.

Why 4x down and not SVD's 8x: at 64 x 96 an 8x autoencoder leaves 8 x 12 latents, and a 5 cm block
(about 8 px wide in our frames) would shrink to a single latent cell, its colour and its edges
mixed with the table around it. 4x keeps a block at about 2 x 2 cells, and 16 x 24 latents are
still a quarter of the pixel grid's positions (a twelfth of its numbers: 4 channels instead of 3,
16 times fewer positions), which is what makes latent diffusion cheap.

It is a *KL* autoencoder (as SD's and SVD's): the encoder gives a mean and a log-variance per
latent, training decodes a sample and adds a small KL penalty towards N(0, 1), so nearby latents
decode to similar frames, a smooth space for diffusion to move in. ``encode`` returns the mean
(deterministic), multiplied by ``scale_factor``: 1 / std of the latents, measured on data after
training (:meth:`KLAutoencoder.measure_scale`), so the diffusion model sees unit-variance latents
(SVD's v-scalings assume sigma_data = 1).
"""
from __future__ import annotations

from dataclasses import asdict, dataclass
from functools import partial

import torch
from torch import nn
from torch.nn import functional as F

from .blocks import group_norm
from .frames import check_frames
from .time_ids import noise_augment


@dataclass
class AutoencoderConfig:
    """Sizes. The frame is first folded 2x2 into channels (pixel unshuffle: 64 x 96 x 3 ->
    32 x 48 x 12), then ``channels[i]`` at each further level, halving the size between levels;
    the decoder mirrors it and ends with a pixel shuffle. Total downsampling: 2 * 2^(levels-1).

    Why fold instead of convolving at full size: every layer at 64 x 96 costs four times one at
    32 x 48, and on a CPU those full-size layers were a third of the training step for no gain in
    PSNR that a sub-pixel output layer does not also give.
    """
    image_hw: tuple = (64, 96)
    channels: tuple = (32, 64)
    latent_channels: int = 4
    encoder_blocks: int = 1        # residual blocks per level in the encoder
    decoder_blocks: int = 2        # ... in the decoder (decoding is the harder half)
    kl_weight: float = 1e-6

    def __post_init__(self):
        self.image_hw, self.channels = tuple(self.image_hw), tuple(self.channels)
        f = self.downsample_factor
        if self.image_hw[0] % f or self.image_hw[1] % f:
            raise ValueError(f"image_hw {self.image_hw} must be divisible by {f}")

    @property
    def downsample_factor(self) -> int:
        return 2 ** len(self.channels)

    @property
    def latent_hw(self) -> tuple[int, int]:
        return (self.image_hw[0] // self.downsample_factor, self.image_hw[1] // self.downsample_factor)

    def to_dict(self) -> dict:
        d = asdict(self)
        d["image_hw"], d["channels"] = list(self.image_hw), list(self.channels)
        return d

    @classmethod
    def from_profile(cls, name: str | None = None) -> "AutoencoderConfig":
        """The autoencoder of a profile's ``vdm.autoencoder`` section (``None``: the active one)."""
        from ttlib.config import profile_dict

        p = profile_dict(name)
        a = p["vdm"]["autoencoder"]
        return cls(image_hw=p["sim"]["image_hw"], channels=a["channels"],
                   encoder_blocks=a["encoder_blocks"], decoder_blocks=a["decoder_blocks"])


class AEResBlock(nn.Module):
    """norm-SiLU-conv3x3 twice with a skip connection (no time embedding: nothing is noisy here)."""

    def __init__(self, c_in: int, c_out: int):
        super().__init__()
        self.norm1, self.conv1 = group_norm(c_in), nn.Conv2d(c_in, c_out, 3, padding=1)
        self.norm2, self.conv2 = group_norm(c_out), nn.Conv2d(c_out, c_out, 3, padding=1)
        self.skip = nn.Conv2d(c_in, c_out, 1) if c_in != c_out else nn.Identity()

    def forward(self, x):
        h = self.conv1(F.silu(self.norm1(x)))
        return self.skip(x) + self.conv2(F.silu(self.norm2(h)))


class Encoder(nn.Module):
    """(N, 3, H, W) in [-1, 1] -> (mean, logvar), each (N, 4, H/4, W/4)."""

    def __init__(self, cfg: AutoencoderConfig):
        super().__init__()
        ch = cfg.channels
        layers: list[nn.Module] = [nn.PixelUnshuffle(2), nn.Conv2d(12, ch[0], 3, padding=1)]
        for i, c in enumerate(ch):
            if i > 0:
                layers.append(nn.Conv2d(ch[i - 1], c, 3, stride=2, padding=1))   # 2x down
            layers += [AEResBlock(c, c) for _ in range(cfg.encoder_blocks)]
        layers += [AEResBlock(ch[-1], ch[-1]), group_norm(ch[-1]), nn.SiLU(),
                   nn.Conv2d(ch[-1], 2 * cfg.latent_channels, 3, padding=1)]
        self.net = nn.Sequential(*layers)

    def forward(self, x):
        mean, logvar = self.net(x).chunk(2, dim=1)
        return mean, logvar.clamp(-30.0, 20.0)


class Decoder(nn.Module):
    """(N, 4, h, w) unscaled latents -> (N, 3, 4h, 4w), roughly in [-1, 1]."""

    def __init__(self, cfg: AutoencoderConfig):
        super().__init__()
        ch = cfg.channels[::-1]
        layers: list[nn.Module] = [nn.Conv2d(cfg.latent_channels, ch[0], 3, padding=1),
                                   AEResBlock(ch[0], ch[0])]
        for i, c in enumerate(ch):
            if i > 0:
                layers += [nn.Upsample(scale_factor=2.0, mode="nearest"),
                           nn.Conv2d(ch[i - 1], c, 3, padding=1)]
            layers += [AEResBlock(c, c) for _ in range(cfg.decoder_blocks)]
        # 12 channels at half size, unfolded into the 2 x 2 pixels they stand for (sub-pixel output).
        layers += [group_norm(ch[-1]), nn.SiLU(), nn.Conv2d(ch[-1], 12, 3, padding=1),
                   nn.PixelShuffle(2)]
        self.net = nn.Sequential(*layers)

    def forward(self, z):
        return self.net(z)


class KLAutoencoder(nn.Module):
    """``encode(frames) -> scaled latents``; ``decode(latents) -> frames in [-1, 1]``.

    Frames are channel-first, (..., 3, H, W), uint8 or float in [0, 1] (any leading dimensions:
    a batch of images or a batch of videos); latents are (..., 4, H/4, W/4).
    """

    def __init__(self, cfg: AutoencoderConfig | None = None, **kwargs):
        super().__init__()
        self.cfg = cfg or AutoencoderConfig(**kwargs)
        self.encoder, self.decoder = Encoder(self.cfg), Decoder(self.cfg)
        # 1 / std of the latents, measured after training; saved with the weights.
        self.register_buffer("scale_factor", torch.tensor(1.0))

    # -- the raw halves, on [-1, 1] frames (N, 3, H, W) and unscaled latents ----------------------
    def posterior(self, x_pm1: torch.Tensor):
        return self.encoder(x_pm1)

    def reconstruct(self, x_pm1: torch.Tensor, sample: bool = True):
        """Training forward: (reconstruction in [-1, 1]-ish, mean, logvar)."""
        mean, logvar = self.encoder(x_pm1)
        z = mean + torch.randn_like(mean) * (0.5 * logvar).exp() if sample else mean
        return self.decoder(z), mean, logvar

    def forward(self, x_pm1: torch.Tensor):
        """The training pass (what ``fit`` calls, through DistributedDataParallel if it wraps us)."""
        return self.reconstruct(x_pm1, sample=True)

    # -- the public interface -------------------------------------------------------------------
    def encode(self, frames, noise_aug_strength: float = 0.0, sample: bool = False,
               generator: torch.Generator | None = None) -> torch.Tensor:
        """Frames (..., 3, H, W) uint8 or [0, 1] -> latents (..., 4, h, w), times scale_factor.

        ``noise_aug_strength``: Gaussian noise of this std added to the frames in [-1, 1] before
        encoding (SVD's noise augmentation of the conditioning frame; This&That fixes it at 0.1).
        """
        x = check_frames(frames, self.cfg.image_hw, "frames")
        lead = x.shape[:-3]
        x = x.reshape(-1, *x.shape[-3:]).to(self.scale_factor.device)
        if noise_aug_strength:
            x = noise_augment(x, noise_aug_strength, generator)
        mean, logvar = self.encoder(x)
        z = mean + torch.randn_like(mean) * (0.5 * logvar).exp() if sample else mean
        return (z * self.scale_factor).reshape(*lead, *z.shape[1:])

    def decode(self, latents: torch.Tensor, clamp: bool = True) -> torch.Tensor:
        """Scaled latents (..., 4, h, w) -> frames (..., 3, H, W) float in [-1, 1].

        ``ttlib.vdm.frames.to_uint8`` turns them into displayable uint8 frames.
        """
        c, (h, w) = self.cfg.latent_channels, self.cfg.latent_hw
        if latents.ndim < 4 or tuple(latents.shape[-3:]) != (c, h, w):
            raise ValueError(f"latents must be (..., {c}, {h}, {w}), got {tuple(latents.shape)}")
        lead = latents.shape[:-3]
        z = latents.reshape(-1, c, h, w) / self.scale_factor
        x = self.decoder(z.to(self.scale_factor.dtype))
        x = x.clamp(-1, 1) if clamp else x
        return x.reshape(*lead, *x.shape[1:])

    @torch.no_grad()
    def measure_scale(self, frames, batch_size: int = 64) -> float:
        """Set ``scale_factor`` = 1 / std of the (unscaled) latent means over ``frames``; return it."""
        x = check_frames(frames, self.cfg.image_hw, "frames")
        x = x.reshape(-1, *x.shape[-3:])
        was = self.training
        self.eval()
        means = [self.encoder(x[i:i + batch_size].to(self.scale_factor.device))[0]
                 for i in range(0, len(x), batch_size)]
        self.train(was)
        std = torch.cat(means).float().std()
        if not torch.isfinite(std) or std <= 0:
            raise ValueError(f"the latents have std {float(std)}: measure on more than one frame")
        self.scale_factor.fill_(1.0 / float(std))
        return float(self.scale_factor)


def autoencoder_loss(model: KLAutoencoder, batch) -> tuple[torch.Tensor, dict]:
    """L1 between frames and reconstructions + kl_weight * KL(q(z|x) || N(0, 1)), per element.

    L1 (not L2) keeps edges sharp; the KL weight is tiny (1e-6, as SD's autoencoder), enough to keep
    the latent space smooth without blurring. ``batch``: (N, 3, H, W) uint8 (or a 1-tuple of it).
    """
    frames = batch[0] if isinstance(batch, (tuple, list)) else batch
    cfg = getattr(model, "module", model).cfg          # under torchrun, fit hands us a DDP wrapper
    x = check_frames(frames, cfg.image_hw)
    recon, mean, logvar = model(x)
    l1 = (recon - x).abs().mean()
    kl = 0.5 * (mean.square() + logvar.exp() - 1.0 - logvar).mean()
    return l1 + cfg.kl_weight * kl, {"l1": l1.item(), "kl": kl.item()}


@torch.no_grad()
def reconstruction_psnr(model: KLAutoencoder, frames, batch_size: int = 64) -> float:
    """PSNR (dB) of encode -> decode against the frames, over all of them (frames in [0, 1] scale)."""
    from ttlib.eval.video import psnr_from_mse

    x = check_frames(frames, model.cfg.image_hw).reshape(-1, 3, *model.cfg.image_hw)
    was = model.training
    model.eval()
    se, n = 0.0, 0
    for i in range(0, len(x), batch_size):
        xb = x[i:i + batch_size].to(model.scale_factor.device)
        rec = model.decoder(model.encoder(xb)[0]).clamp(-1, 1)
        se += float(((rec - xb) / 2).square().sum())
        n += xb.numel()
    model.train(was)
    return psnr_from_mse(se / n)


def train_autoencoder(frames, steps: int, run_dir=None, cfg: AutoencoderConfig | None = None,
                      batch_size: int = 16, lr: float = 2e-3, warmup_steps: int = 50, seed: int = 0,
                      val_frames=None, progress: bool = True, scale_frames: int = 512):
    """Train the autoencoder on frames (N, 3, H, W) uint8 with ``ttlib.train.fit``; return
    (model, TrainResult). Afterwards the latent scale is measured on up to ``scale_frames`` training
    frames and stored in the model (and in the checkpoint); with ``val_frames`` the held-out PSNR
    is measured and written into the checkpoint's JSON.

    A cosine schedule suits these short runs: a high rate early, small steps at the end for detail.
    """
    from ttlib.train import TrainConfig, fit, load_checkpoint, save_checkpoint, update_metrics

    cfg = cfg or AutoencoderConfig.from_profile()
    frames = torch.as_tensor(frames)
    check_frames(frames[:2], cfg.image_hw, "training frames", leading=1)
    if frames.dtype != torch.uint8:
        raise ValueError(f"training frames are stored as uint8 (N, 3, H, W), got {frames.dtype}")
    model = KLAutoencoder(cfg)
    tcfg = TrainConfig(steps=steps, batch_size=batch_size, lr=lr, warmup_steps=warmup_steps,
                       schedule="cosine", seed=seed, desc="autoencoder", progress=progress,
                       log_every=20)
    config = {"autoencoder": cfg.to_dict(), "frames": int(len(frames))}
    res = fit(model, autoencoder_loss, (frames,), tcfg, run_dir=run_dir, config=config)
    model = res.model
    idx = torch.randperm(len(frames), generator=torch.Generator().manual_seed(seed))[:scale_frames]
    scale = model.measure_scale(frames[idx])
    metrics = {"scale_factor": scale}
    if val_frames is not None:
        metrics["val_psnr_db"] = reconstruction_psnr(model, val_frames)
    res.metrics.update({k: [v] for k, v in metrics.items()})
    if res.checkpoint is not None:   # store the measured scale with the weights
        ckpt = load_checkpoint(res.checkpoint)
        ckpt["model"]["scale_factor"] = model.scale_factor.detach().clone()
        save_checkpoint(res.checkpoint, ckpt)
        update_metrics(res.checkpoint, metrics)
    return model, res


def decoder_loss(model: KLAutoencoder, batch, loss: str = "mse",
                 latent_noise: float = 0.0) -> tuple[torch.Tensor, dict]:
    """The decoder fine-tune's loss: decode(encoder mean [+ noise]) against the frames.

    The encoder is frozen, so the latents it gives (what the video model was trained on) do not
    move. ``loss``: "mse" (what PSNR measures) or "l1". ``latent_noise``: Gaussian noise of this
    std, in units of the latents' std, added to the latents before decoding, so that the decoder
    also learns to draw frames from latents a little off the encoder's (a video model's are).
    ``batch``: (N, 3, H, W) uint8 (or a 1-tuple of it).
    """
    if loss not in ("mse", "l1"):
        raise ValueError(f'loss must be "mse" or "l1", got {loss!r}')
    frames = batch[0] if isinstance(batch, (tuple, list)) else batch
    m = getattr(model, "module", model)
    x = check_frames(frames, m.cfg.image_hw)
    with torch.no_grad():
        z = m.encoder(x)[0]
        if latent_noise:
            z = z + torch.randn_like(z) * (latent_noise / m.scale_factor)   # 1 / scale = latent std
    err = m.decoder(z) - x
    mse, l1 = err.square().mean(), err.abs().mean()
    return (mse if loss == "mse" else l1), {"mse": mse.item(), "l1": l1.item()}


def encoder_fingerprint(model: KLAutoencoder) -> str:
    """SHA-256 of the encoder's weights and the latent scale: equal exactly when two autoencoders
    give the same latents."""
    import hashlib

    h = hashlib.sha256()
    for k, v in sorted(model.encoder.state_dict().items()):
        h.update(k.encode())
        h.update(v.detach().float().cpu().numpy().tobytes())
    h.update(model.scale_factor.detach().float().cpu().numpy().tobytes())
    return h.hexdigest()[:16]


def finetune_decoder(model: KLAutoencoder, frames, steps: int, run_dir=None, batch_size: int = 16,
                     lr: float = 5e-4, warmup_steps: int = 50, seed: int = 1, val_frames=None,
                     loss: str = "mse", latent_noise: float = 0.0, progress: bool = True):
    """Train the decoder alone for ``steps`` more steps (``loss`` "mse" as SD's "ft-MSE" decoder, or
    "l1"; ``latent_noise``: see :func:`decoder_loss`); return (model, TrainResult).

    Why the decoder only: the encoder, and with it every latent and the measured ``scale_factor``,
    stays exactly as it was, so a video model trained on those latents can use the new decoder
    without being trained again. Why latent noise: a decoder fitted to the encoder's exact latents
    reconstructs best (laptop: 32.4 dB) but draws a video model's latents, which lie off them,
    worse than the first phase's decoder did; noise of 0.1 latent std keeps most of the gain and
    most of the plans' quality (notes/LOG.md: the same plans decoded by each decoder).
    """
    from ttlib.train import TrainConfig, fit, update_metrics

    frames = torch.as_tensor(frames)
    if frames.dtype != torch.uint8:
        raise ValueError(f"training frames are stored as uint8 (N, 3, H, W), got {frames.dtype}")
    check_frames(frames[:2], model.cfg.image_hw, "training frames", leading=1)
    model.requires_grad_(True).train()
    model.encoder.requires_grad_(False)     # the latent space the video model knows stays put
    tcfg = TrainConfig(steps=steps, batch_size=batch_size, lr=lr, warmup_steps=warmup_steps,
                       schedule="cosine", seed=seed, desc="decoder fine-tune", progress=progress,
                       log_every=20)
    # the encoder's fingerprint: a run folder left by another first phase must not be resumed
    config = {"autoencoder": model.cfg.to_dict(), "frames": int(len(frames)),
              "decoder_finetune": {"loss": loss, "latent_noise": latent_noise,
                                   "encoder_sha256": encoder_fingerprint(model)}}
    res = fit(model, partial(decoder_loss, loss=loss, latent_noise=latent_noise), (frames,), tcfg,
              run_dir=run_dir, config=config)
    model = res.model
    metrics = {"scale_factor": float(model.scale_factor)}   # a buffer: the optimizer never moves it
    if val_frames is not None:
        metrics["val_psnr_db"] = reconstruction_psnr(model, val_frames)
    res.metrics.update({k: [v] for k, v in metrics.items()})
    if res.checkpoint is not None:
        update_metrics(res.checkpoint, metrics)
    return model, res
