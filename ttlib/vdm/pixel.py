"""The AVDC-like baseline: the same video diffusion model, in pixel space at low resolution.

AVDC (Ko et al. 2023, "Learning to Act from Actionless Videos through Dense Correspondences")
imagines a plan with a diffusion model that works on the frames themselves, downsampled (48 x 64
and 7 frames on Bridge), conditioned on the text and on the first frame concatenated to the noisy
frames. This&That retrains it in its simulator and runs DiVA on its plans (Table 3, "AVDC + DiVA").

The course gets the same baseline by swapping one part of its own pipeline: where the latent model
reads a learned autoencoder, this one reads a :class:`PixelCodec`, which has no weights at all:

    encode    frames (..., 3, 64, 96) in [-1, 1] -> area average to (..., 3, 16, 24), times s
    decode    (..., 3, 16, 24) / s -> bilinear upsample back to (..., 3, 64, 96)

16 x 24 is the latent model's own grid (a quarter of the camera's side, as AVDC's 48 x 64 is a
fraction of Bridge's frames), so both models run the same UNet on the same number of positions and
differ only in what a position holds: three colours here, four learned channels there. ``s`` is
1 / std of the downsampled training frames, measured once before training (as the autoencoder's
``scale_factor``), so the diffusion model sees about unit variance (sigma_data = 1).

The model is a V+L :class:`~ttlib.vdm.model.VideoModel` trained from scratch on the demonstrations,
with no stage-0 pretraining (AVDC has none) and no loss weights (plain EDM). Its plans are sampled
without the course's static-camera prior (``keep_still=False``), which AVDC does not have either:

    res = train_avdc_like("runs/data/train", run_dir="runs/vdm/avdc_like")
    model, codec = load_avdc_like(res.checkpoint)
    frames = generate(first_frame, prompt, model=model, autoencoder=codec, keep_still=False)
    # (T, 64, 96, 3) uint8, frame 0 the given one
"""
from __future__ import annotations

from dataclasses import asdict, dataclass
from pathlib import Path

import torch
from torch import nn
from torch.nn import functional as F

from .frames import check_frames
from .time_ids import noise_augment

CODEC_KEY = "pixel_codec"     # the codec's settings in a checkpoint's config (a latent model has none)
STAGE = "avdc_like"           # the reproduce stage and the profile's vdm section of the baseline
REPRODUCE_HINT = f"`python -m ttlib reproduce --stages train_{STAGE}`"


@dataclass
class PixelCodecConfig:
    """Sizes of the pixel codec: the camera's frames and the grid they are averaged down to.

    ``latent_channels`` is 3, the colours. The UNet is told so (``unet_channels``) instead of
    being fed a fourth, constant channel: its config already names its input and output channels,
    and a constant channel would be one more quarter of the output to denoise from pure noise,
    carrying nothing.
    """
    image_hw: tuple = (64, 96)
    latent_hw: tuple = (16, 24)
    latent_channels: int = 3

    def __post_init__(self):
        self.image_hw, self.latent_hw = tuple(self.image_hw), tuple(self.latent_hw)
        if self.latent_channels != 3:
            raise ValueError(f"a pixel codec keeps the 3 colours, got latent_channels "
                             f"{self.latent_channels}")
        if any(side % cells for side, cells in zip(self.image_hw, self.latent_hw)):
            raise ValueError(f"image_hw {self.image_hw} must be a whole multiple of latent_hw "
                             f"{self.latent_hw} (each grid cell averages whole pixels)")

    def to_dict(self) -> dict:
        d = asdict(self)
        d["image_hw"], d["latent_hw"] = list(self.image_hw), list(self.latent_hw)
        return d

    @classmethod
    def from_profile(cls, name: str | None = None) -> "PixelCodecConfig":
        """The camera's size (``sim.image_hw``) averaged to the video model's grid (``vdm.latent_hw``)."""
        from ttlib.config import profile_dict

        p = profile_dict(name)
        return cls(image_hw=p["sim"]["image_hw"], latent_hw=p["vdm"]["latent_hw"])


class PixelCodec(nn.Module):
    """Stands in for :class:`~ttlib.vdm.autoencoder.KLAutoencoder` wherever the video pipeline takes
    an autoencoder (``ClipDataset``, ``generate``): the same ``encode`` / ``decode`` / ``cfg`` /
    ``scale_factor``, no weights.

    Frames are channel-first, (..., 3, H, W), uint8 or float in [0, 1]; "latents" are the
    downsampled frames in [-1, 1] times ``scale_factor``, (..., 3, h, w).
    """

    def __init__(self, cfg: PixelCodecConfig | None = None, scale_factor: float = 1.0, **kwargs):
        super().__init__()
        self.cfg = cfg or PixelCodecConfig(**kwargs)
        # a buffer, so that .to(device) moves it and encode / decode follow it, as the autoencoder's
        self.register_buffer("scale_factor", torch.tensor(float(scale_factor)))

    def downsample(self, x_pm1: torch.Tensor) -> torch.Tensor:
        """(N, 3, H, W) -> (N, 3, h, w): each cell the mean of the pixels it covers (area)."""
        return F.adaptive_avg_pool2d(x_pm1, self.cfg.latent_hw)

    def encode(self, frames, noise_aug_strength: float = 0.0, sample: bool = False,
               generator: torch.Generator | None = None) -> torch.Tensor:
        """Frames (..., 3, H, W) uint8 or [0, 1] -> (..., 3, h, w), times scale_factor.

        ``noise_aug_strength``: Gaussian noise of this std added to the frames in [-1, 1] before
        the average, as the autoencoder does (SVD's noise augmentation of the conditioning frame).
        ``sample`` is accepted for the autoencoder's signature: there is no posterior to sample.
        """
        x = check_frames(frames, self.cfg.image_hw, "frames")
        lead = x.shape[:-3]
        x = x.reshape(-1, *x.shape[-3:]).to(self.scale_factor.device)
        if noise_aug_strength:
            x = noise_augment(x, noise_aug_strength, generator)
        z = self.downsample(x) * self.scale_factor
        return z.reshape(*lead, *z.shape[1:])

    def decode(self, latents: torch.Tensor, clamp: bool = True) -> torch.Tensor:
        """(..., 3, h, w) times scale_factor -> frames (..., 3, H, W) float in [-1, 1], by a
        bilinear upsample (``ttlib.vdm.frames.to_uint8`` makes them displayable)."""
        c, (h, w) = self.cfg.latent_channels, self.cfg.latent_hw
        if latents.ndim < 4 or tuple(latents.shape[-3:]) != (c, h, w):
            raise ValueError(f"latents must be (..., {c}, {h}, {w}), got {tuple(latents.shape)}")
        lead = latents.shape[:-3]
        z = latents.reshape(-1, c, h, w).float() / self.scale_factor
        x = F.interpolate(z, size=self.cfg.image_hw, mode="bilinear", align_corners=False)
        x = x.clamp(-1, 1) if clamp else x
        return x.reshape(*lead, *x.shape[1:])

    @torch.no_grad()
    def measure_scale(self, frames, batch_size: int = 256) -> float:
        """Set ``scale_factor`` = 1 / std of the downsampled frames in [-1, 1]; return it."""
        x = check_frames(frames, self.cfg.image_hw, "frames")
        x = x.reshape(-1, *x.shape[-3:])
        small = torch.cat([self.downsample(x[i:i + batch_size]) for i in range(0, len(x), batch_size)])
        std = small.std()
        if not torch.isfinite(std) or std <= 0:
            raise ValueError(f"the downsampled frames have std {float(std)}: measure on frames that "
                             "are not all alike")
        self.scale_factor.fill_(1.0 / float(std))
        return float(self.scale_factor)

    def to_dict(self) -> dict:
        """What a checkpoint keeps to rebuild the codec exactly (:meth:`from_dict`)."""
        return {**self.cfg.to_dict(), "scale_factor": float(self.scale_factor)}

    @classmethod
    def from_dict(cls, d: dict) -> "PixelCodec":
        d = dict(d)
        scale = d.pop("scale_factor")
        return cls(PixelCodecConfig(**d), scale_factor=scale)


def unet_channels(codec: PixelCodec) -> dict:
    """UNetConfig fields for a codec: its channels out, twice that in (the noisy frames and the
    first frame, concatenated as AVDC and SVD do)."""
    c = codec.cfg.latent_channels
    return {"in_channels": 2 * c, "out_channels": c}


# -- training -------------------------------------------------------------------------------------
SCALE_EPISODES, SCALE_EVERY = 64, 4   # the scale is measured on every 4th frame of 64 episodes


def _codec_for(episodes: list, run_dir, profile_name: str | None) -> PixelCodec:
    """The profile's codec, its scale measured on the episodes; a run that resumes keeps the scale
    its checkpoint was made with (the training data may have grown since)."""
    from ttlib.train import load_checkpoint

    from .training import episode_frames

    ckpt = Path(run_dir) / "checkpoint.pt" if run_dir is not None else None
    if ckpt is not None and ckpt.is_file():
        stored = load_checkpoint(ckpt).get("config", {}).get(CODEC_KEY)
        if stored is not None:
            return PixelCodec.from_dict(stored)
    codec = PixelCodec(PixelCodecConfig.from_profile(profile_name))
    codec.measure_scale(episode_frames(episodes[:SCALE_EPISODES], SCALE_EVERY))
    return codec


def train_avdc_like(episodes, run_dir=None, steps: int | None = None, profile_name: str | None = None,
                    progress: bool = True, seed: int = 0, limit: int | None = None):
    """Train the AVDC-like baseline with ``ttlib.train.fit`` (it resumes from ``run_dir``); returns
    fit's TrainResult, whose ``checkpoint`` :func:`load_avdc_like` reads.

    episodes: a folder (or list) of demonstrations (a folder's OOD scenes left out). The budget is
    the profile's ``vdm.avdc_like`` (steps, batch_size, lr, schedule, warmup_steps, ema_decay,
    ckpt_every); ``steps`` replaces its steps. The model is a V+L VideoModel of the profile's
    sizes, from scratch, on the pixel codec's frames; the loss is the latent model's (EDM with
    SVD's noise levels and conditioning dropout) without its extra weights, as AVDC has none.
    """
    from ttlib.config import profile_dict
    from ttlib.train import TrainConfig, fit

    from .clips import FLIP_P, ClipDataset
    from .model import VideoModel, video_loss
    from .training import CHECKPOINT_KEY, _episodes

    v = profile_dict(profile_name)["vdm"]
    s = v[STAGE]
    eps = _episodes(episodes, limit)
    codec = _codec_for(eps, run_dir, profile_name)
    model = VideoModel.from_profile("VL", profile_name, unet=unet_channels(codec))
    # no latent cache: averaging a frame costs less than reading it back from disk
    data = ClipDataset(eps, codec, num_frames=v["frames"], flip_p=FLIP_P,
                       noise_aug_strength=v["noise_aug_strength"], progress=progress, cache_dir=None)
    tcfg = TrainConfig(steps=steps or s["steps"], batch_size=s["batch_size"], lr=s["lr"],
                       warmup_steps=s.get("warmup_steps", 100), schedule=s.get("schedule", "cosine"),
                       grad_clip=1.0, ckpt_every=s.get("ckpt_every", 200), seed=seed,
                       ema_decay=s.get("ema_decay"), desc="video avdc-like (VL, pixels)",
                       progress=progress, log_every=10)
    provenance = {CHECKPOINT_KEY: model.settings, "stage": STAGE, "clips": len(data),
                  CODEC_KEY: codec.to_dict()}
    drop = float(v.get("cond_dropout", 0.1))
    return fit(model, lambda m, b: video_loss(m, b, drop), data.sample, tcfg, run_dir=run_dir,
               config=provenance)


def load_avdc_like(path):
    """(model, codec) of a checkpoint :func:`train_avdc_like` made, the model in eval mode.

    A latent video model's checkpoint is refused: its UNet reads the autoencoder's four channels,
    not the codec's three colours."""
    from ttlib.train import load_checkpoint

    from .training import CHECKPOINT_KEY, load_video_model

    stored = load_checkpoint(path).get("config", {})
    if CODEC_KEY not in stored:
        what = ("a latent video model's checkpoint (it was trained on the autoencoder's latents)"
                if CHECKPOINT_KEY in stored else "not a video-model checkpoint")
        raise ValueError(f"{path} is {what}, not the AVDC-like pixel-space model: make that with "
                         f"train_avdc_like or {REPRODUCE_HINT}")
    codec = PixelCodec.from_dict(stored[CODEC_KEY])
    model = load_video_model(path)
    want = unet_channels(codec)
    have = {k: model.settings["unet"][k] for k in want}
    if have != want:
        raise ValueError(f"{path}: the UNet has channels {have}, but its codec needs {want}; "
                         f"train it again with {REPRODUCE_HINT}")
    return model, codec.eval()
