"""Training the video model in its three steps, each a ``ttlib.train.fit`` run that resumes:

1. the autoencoder on single frames (``train_autoencoder``, in ``autoencoder``);
2. stage 0, the *base* image-to-video model: generic motion clips, no text (mode "V"), the
   stand-in for SVD's internet pretraining;
3. stage 1, the base fine-tuned on the pick-and-place demonstrations, with the text (V+L, the
   paper's language fine-tuning) or without it (V, the paper's vision-only baseline).

Stage 1 starts from stage 0's weights. The stage-0 model has a one-token context (the image
token); the V+L model attends to 24 text tokens as well, and cross-attention does not care how many
tokens it attends to, so the same weights load into either.

    ae, _ = train_autoencoder_on(episodes_dir, steps, run_dir)
    base = train_video_stage("stage0", motion_dir, ae, run_dir=..., mode="V")
    vl = train_video_stage("stage1", demos_dir, ae, run_dir=..., mode="VL", init=base.checkpoint)
"""
from __future__ import annotations

from pathlib import Path

import torch

from .. import config
from .autoencoder import AutoencoderConfig, KLAutoencoder, train_autoencoder
from .clips import ClipDataset
from .model import VideoModel, video_loss

CHECKPOINT_KEY = "video_model"


def episode_frames(episodes, every: int = 1) -> torch.Tensor:
    """Every ``every``-th frame of each episode, stacked: (N, 3, H, W) uint8 (autoencoder data)."""
    import numpy as np

    from .frames import frames_to_tensor

    if every < 1:
        raise ValueError(f"every must be >= 1, got {every}")
    out = [frames_to_tensor(np.asarray(ep.frames[::every])) for ep in episodes]
    if not out:
        raise ValueError("no episodes to take frames from")
    return torch.cat(out)


def _episodes(source, limit=None, ood=False):
    from ttlib.data.episodes import load_folder

    if isinstance(source, (str, Path)):
        eps = load_folder(source, limit=limit, ood=ood)
        if not eps:
            raise ValueError(f"{source} lists no episodes (ood={ood})")
        return eps
    return list(source)[:limit]


def train_autoencoder_on(episodes, steps: int | None = None, run_dir=None, val_episodes=None,
                         profile_name: str | None = None, every: int = 2, progress: bool = True):
    """The profile's autoencoder trained on the frames of ``episodes`` (a folder or a list)."""
    from ttlib.config import profile_dict

    a = profile_dict(profile_name)["vdm"]["autoencoder"]
    cfg = AutoencoderConfig.from_profile(profile_name)
    frames = episode_frames(_episodes(episodes), every)
    val = episode_frames(_episodes(val_episodes), 4) if val_episodes is not None else None
    return train_autoencoder(frames, steps or a["steps"], run_dir=run_dir, cfg=cfg,
                             batch_size=a["batch_size"], lr=a["lr"], val_frames=val, progress=progress)


def load_autoencoder(path) -> KLAutoencoder:
    """The autoencoder of a checkpoint (weights and the measured scale_factor), frozen, in eval mode."""
    from ttlib.train import load_checkpoint

    ckpt = load_checkpoint(path)
    stored = ckpt.get("config", {}).get("autoencoder")
    if stored is None:
        raise ValueError(f"{path} is not an autoencoder checkpoint (no 'autoencoder' in its config)")
    model = KLAutoencoder(AutoencoderConfig(**stored))
    model.load_state_dict(ckpt["ema"] if ckpt.get("ema") is not None else ckpt["model"])
    return model.eval().requires_grad_(False)


def train_video_stage(stage: str, episodes, autoencoder: KLAutoencoder, run_dir=None,
                      mode: str | None = None, init=None, steps: int | None = None,
                      profile_name: str | None = None, limit: int | None = None, seed: int = 0,
                      progress: bool = True, cache_dir="auto", settings: dict | None = None,
                      unet: dict | None = None):
    """Train stage "stage0" or "stage1" with ``ttlib.train.fit``; returns fit's TrainResult.

    episodes: a folder (or list) of episodes; for stage 1 the demonstrations (OOD scenes left out).
    mode: "V" or "VL" (stage 0 is always "V": its clips have no text). init: a checkpoint whose
    weights start the run (stage 1 starts from stage 0), or a VideoModel. cache_dir: where the
    clips' latents are kept between stages ("auto": ``latent_cache`` beside run_dir; None: none).
    settings: training settings that replace the profile's for this stage (steps, batch_size, lr,
    schedule, warmup_steps, ema_decay, ckpt_every, motion_weight, locator_weight, locator_clips,
    locator_diffuse, track_weight, block_weight, block_weight_all, block_contrast, faint_oversample,
    twin_oversample, end_weight), e.g. a longer run. unet:
    UNetConfig fields that replace the profile's (e.g. ``{"pooled_context": True}``;
    ``{"locator": True}`` with a ``locator_weight`` or ``track_weight`` setting trains the head of
    ``ttlib.vdm.locator``; the block weights need no head).
    """
    from ttlib.config import profile_dict
    from ttlib.train import TrainConfig, fit

    if stage not in ("stage0", "stage1"):
        raise ValueError(f"stage must be 'stage0' or 'stage1', got {stage!r}")
    v = profile_dict(profile_name)["vdm"]
    mode = "V" if stage == "stage0" else (mode or v["mode"])
    s = {**v[stage], **(settings or {})}
    model = VideoModel.from_profile(mode, profile_name, unet=unet)
    if init is not None:
        init_weights(model, init)
    if cache_dir == "auto":
        cache_dir = Path(run_dir).parent / "latent_cache" if run_dir is not None else None
    locate = float(s.get("locator_weight", 0.0))
    track = float(s.get("track_weight", 0.0))
    block = float(s.get("block_weight", 0.0))
    faint = float(s.get("faint_oversample", 0.0))
    twin = float(s.get("twin_oversample", 0.0))
    if (locate or track) and not model.settings["unet"].get("locator"):
        raise ValueError("locator_weight or track_weight > 0 needs the UNet's locator head: "
                         "pass unet={'locator': True}")
    data = ClipDataset(_episodes(episodes, limit), autoencoder, num_frames=v["frames"],
                       flip_p=0.45, noise_aug_strength=v["noise_aug_strength"], progress=progress,
                       cache_dir=cache_dir, points=bool(locate or track or block or faint or twin))
    if faint:   # clips whose named block is faint drawn more often (ClipDataset.faint_pick_weights)
        data.episode_weights = data.faint_pick_weights(faint)
    if twin:    # and those whose named block has a colour twin (ClipDataset.twin_pick_weights)
        weights = data.twin_pick_weights(twin)
        data.episode_weights = weights if data.episode_weights is None else data.episode_weights * weights
    tcfg = TrainConfig(steps=steps or s["steps"], batch_size=s["batch_size"], lr=s["lr"],
                       warmup_steps=s.get("warmup_steps", 100), schedule=s.get("schedule", "cosine"),
                       grad_clip=1.0, ckpt_every=s.get("ckpt_every", 200), seed=seed,
                       ema_decay=s.get("ema_decay"), desc=f"video {stage} ({mode})", progress=progress,
                       log_every=10)
    provenance = {CHECKPOINT_KEY: model.settings, "stage": stage, "clips": len(data),
                  "autoencoder": autoencoder.cfg.to_dict(),
                  "scale_factor": float(autoencoder.scale_factor),
                  # from the repo root (an absolute path named /work/main/..., true on one machine only)
                  "init": None if init is None else (str(config.repo_relative(init))
                                                      if not isinstance(init, torch.nn.Module)
                                                      else "a model given in memory")}
    drop = float(v.get("cond_dropout", 0.1))
    motion = float(s.get("motion_weight", 0.0))
    if motion:                      # recorded only when used, so older run folders still resume
        provenance["motion_weight"] = motion
    if locate:
        provenance["locator_weight"] = locate
    if track:
        provenance["track_weight"] = track
    block_all = bool(s.get("block_weight_all", False)) and block > 0
    if block:
        provenance["block_weight"] = block
    if block_all:
        provenance["block_weight_all"] = True
    contrast = bool(s.get("block_contrast", False)) and block > 0
    if contrast:
        provenance["block_contrast"] = True
    if faint:
        provenance["faint_oversample"] = faint
    if twin:
        provenance["twin_oversample"] = twin
    end = float(s.get("end_weight", 0.0))
    if end:
        provenance["end_weight"] = end
    extra = int(s.get("locator_clips", 0)) if (locate or track) else 0
    diffuse = bool(s.get("locator_diffuse", False)) and extra > 0
    if extra:   # the locator's high-noise clips come on top of the batch (see video_loss)
        provenance["locator_clips"] = extra
    if diffuse:
        provenance["locator_diffuse"] = True
    sample = data.sample if not extra else (lambda n, g: data.sample(n + extra, g))
    return fit(model, lambda m, b: video_loss(m, b, drop, motion, locate, extra, diffuse, track, block,
                                                block_all, end, contrast),
               sample, tcfg, run_dir=run_dir, config=provenance)


def init_weights(model: VideoModel, source) -> None:
    """Start ``model`` from another video model's weights (the UNet and the image encoder):
    ``source`` is a checkpoint path or a trained VideoModel."""
    from ttlib.train import load_checkpoint

    if isinstance(source, torch.nn.Module):
        state, path = source.state_dict(), "the given model"
    else:
        ckpt, path = load_checkpoint(source), source
        state = ckpt["ema"] if ckpt.get("ema") is not None else ckpt["model"]
    missing, unexpected = model.load_state_dict(state, strict=False)
    # a pooled-context path or cross-attention-only layers the source lacks start at their init
    # (their last layer is zero: a no-op)
    missing = [k for k in missing if not any(part in k for part in (".context_embed.", ".text_attn.",
                                                                      ".locator."))]
    # and a model without the locator head may start from one with it (the head is left behind)
    unexpected = [k for k in unexpected if ".locator." not in k]
    if missing or unexpected:
        raise ValueError(f"{path} does not fit this video model: missing {missing[:5]}, "
                         f"unexpected {unexpected[:5]}")


def load_video_model(path, expect: dict | None = None) -> VideoModel:
    """A trained video model from its checkpoint, in eval mode. With ``expect`` (settings, e.g.
    ``VideoModel.from_profile().settings``), a checkpoint of another configuration is refused."""
    from ttlib.train import load_checkpoint

    ckpt = load_checkpoint(path)
    stored = ckpt.get("config", {}).get(CHECKPOINT_KEY)
    if stored is None:
        raise ValueError(f"{path} is not a video-model checkpoint (no '{CHECKPOINT_KEY}' in its config)")
    if expect is not None:
        diffs = [f"{k}: checkpoint has {stored.get(k)!r}, expected {want!r}"
                 for k, want in expect.items() if stored.get(k) != want]
        if diffs:
            raise ValueError(f"{path} holds another video-model configuration:\n  " + "\n  ".join(diffs))
    model = VideoModel.from_settings(stored)
    model.load_state_dict(ckpt["ema"] if ckpt.get("ema") is not None else ckpt["model"])
    return model.eval().requires_grad_(False)
