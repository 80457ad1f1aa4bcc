"""The gesture ControlNet: a branch beside the stage-1 UNet that reads "this" and "there".

This&That's stage 2 (the paper's "Gesture Conditioning Branch Details"): the branch is a copy of the
UNet's time embedding, encoder (down blocks) and middle block; its input is a new convolution over
12 channels, the channel-wise concatenation of

    y_gest = Z([ noisy latents ; M_p(E(I_0)) ; E(C_gest) ])        (B*T, 4 + 4 + 4, h, w)

the noisy latents, the first frame's latent under a latent mask M_p (zeroed for a clip with
probability p, on the branch side only: the UNet always sees it), and the gesture latents (the
encoded gesture images of ``ttlib.data.gestures``: two frames carry a point, the others are zeros).
The branch hears the same context (text ; image token) as the UNet. Each of its skip maps, and its
middle output, goes through a zero-initialised 1 x 1 convolution and is added to the UNet's
matching skip (and middle), as diffusers' ControlNet adds its residuals. In the paper the UNet
stays frozen (``BranchConfig.tune_unet=False``, the default).

What the course's shipped V+L+G adds (measured in notes/LOG.md, the recipe in ``ttlib.config``):
a frozen UNet trained on 400 scenes draws the carried block from the prompt's colour words, so with
"put this to there" the branch's plans took the right block and drew nothing at the goal. Its
later phases train a copy of the UNet beside the branch (``tune_unet``) and add the pointer
(``pointer``, ``ttlib.vdm.pointer``): the look of the block under "this", read from the first
frame and added to the context. Of 16 validation scenes the deictic plans aligned 1 to 3 with
the UNet frozen, 3 with it tuned, and 12 with it tuned and the pointer.

Why the concatenation: a gesture is two blobs in two of T frames; a branch that saw only those
(the naive ControlNet, ``inputs="gesture"``) has nothing to relate them to, while with the noisy
video and the first frame beside them, the encoder sees where the blob lies in the scene.

Because every output convolution starts at zero, a fresh branch adds exactly nothing: the combined
model is the stage-1 UNet until training moves the zero convolutions (tested).

The input convolution: the official code starts all 12 input channels at zero. ``conv_in_init=
"copy"`` (the course's default) copies the UNet's own input convolution into the 8 channels it
already knows (noisy and first-frame latents) and starts the 4 gesture channels at zero, as
diffusers' ControlNet copies ``conv_in`` and adds a zero-initialised condition embedding: the
copied encoder then sees the scene from the first step instead of zeros, which matters on a CPU
budget of a few thousand steps; the output is still exactly the UNet's at the start.
"""
from __future__ import annotations

import copy
import hashlib
from dataclasses import asdict, dataclass

import torch
from torch import nn

from ttlib.diffusion.precond import Precond

from .pointer import PointerToken
from .unet import VideoUNet, concat_first_frame

INPUTS = ("concat", "gesture")
CONV_IN_INITS = ("copy", "zero")
CHECKPOINT_KEY = "gesture_model"


@dataclass
class BranchConfig:
    """What a gesture branch is. ``inputs``: "concat" (the paper's 12 channels) or "gesture" (the
    gesture latents alone: the naive ControlNet of the ablation). ``latent_mask_p``: the probability
    that a training clip's first-frame latent is zeroed on the branch side. ``square_scale``: the
    gesture squares' size against the official code's (0.5 and 2 for the ablations). ``frames``: the
    clip frames that carry the two points at inference (set from the training data: the median key
    frames of its clips, see :func:`inference_key_frames`). ``tune_unet``: False (the paper's
    stage 2) keeps the UNet frozen; True trains a copy of it beside the branch, and the checkpoint
    then carries that copy (the base it started from is left as it was). ``pointer``: the branch
    also adds the look of the block under "this" to the context (``ttlib.vdm.pointer``)."""
    inputs: str = "concat"
    conv_in_init: str = "copy"
    latent_mask_p: float = 0.2
    square_scale: float = 1.0
    frames: tuple = (2, 5)
    tune_unet: bool = False
    pointer: bool = False

    def __post_init__(self):
        self.frames = tuple(int(f) for f in self.frames)
        self.tune_unet, self.pointer = bool(self.tune_unet), bool(self.pointer)
        if self.inputs not in INPUTS:
            raise ValueError(f"inputs must be one of {INPUTS}, got {self.inputs!r}")
        if self.conv_in_init not in CONV_IN_INITS:
            raise ValueError(f"conv_in_init must be one of {CONV_IN_INITS}, got {self.conv_in_init!r}")
        if not 0.0 <= self.latent_mask_p < 1.0:
            raise ValueError(f"latent_mask_p must be in [0, 1), got {self.latent_mask_p}")
        if self.square_scale <= 0:
            raise ValueError(f"square_scale must be > 0, got {self.square_scale}")
        if len(self.frames) != 2 or not 0 < self.frames[0] < self.frames[1]:
            raise ValueError(f"frames must be two clip frames 0 < first < second, got {self.frames}")

    def to_dict(self) -> dict:
        d = asdict(self)
        d["frames"] = list(self.frames)
        return d


def zero_conv(channels_in: int, channels_out: int, kernel: int = 1) -> nn.Conv2d:
    conv = nn.Conv2d(channels_in, channels_out, kernel, padding=kernel // 2)
    nn.init.zeros_(conv.weight)
    nn.init.zeros_(conv.bias)
    return conv


class GestureBranch(nn.Module):
    """The ControlNet branch of one UNet: ``forward`` returns (down_residuals, mid_residual), one
    residual per UNet skip, in the order ``VideoUNet.forward`` adds them."""

    def __init__(self, unet: VideoUNet, cfg: BranchConfig | None = None):
        super().__init__()
        cfg = cfg or BranchConfig()
        self.cfg = cfg
        ch = unet.cfg.channels
        # copies: the branch starts as the UNet's own encoder (ControlNet's "trainable copy")
        self.time_embed = copy.deepcopy(unet.time_embed)
        self.context_embed = copy.deepcopy(unet.context_embed)
        self.down_blocks = copy.deepcopy(unet.down_blocks)
        self.mid_block = copy.deepcopy(unet.mid_block)
        latent = unet.cfg.out_channels
        n_in = 3 * latent if cfg.inputs == "concat" else latent
        self.conv_in = zero_conv(n_in, ch[0], kernel=3)
        if cfg.conv_in_init == "copy" and cfg.inputs == "concat":
            with torch.no_grad():   # [noisy ; first] as the UNet reads them; gesture channels stay 0
                self.conv_in.weight[:, :unet.cfg.in_channels] = unet.conv_in.weight
                self.conv_in.bias.copy_(unet.conv_in.bias)
        self.zero_convs = nn.ModuleList([zero_conv(c, c) for c in unet.skip_channels])
        self.mid_zero = zero_conv(ch[-1], ch[-1])
        self.pointer = PointerToken(latent, unet.cfg.context_dim) if cfg.pointer else None

    # the UNet's own embedding, encoder and middle, run on the branch's copies of their weights
    embed, down, middle = VideoUNet.embed, VideoUNet.down, VideoUNet.middle

    def forward(self, x_in, c_noise, first_latent, gesture, context, time_ids, context_mask=None,
                latent_keep=None):
        """x_in (B, T, 4, h, w): the preconditioned noisy latents (what the UNet gets); first_latent
        (B, 4, h, w); gesture (B, T, 4, h, w) gesture latents; latent_keep (B,) bool: False zeroes
        that clip's first-frame latent here (the latent mask), None keeps every one."""
        b, t = x_in.shape[:2]
        if gesture.shape != x_in.shape:
            raise ValueError(f"gesture latents must be shaped like the noisy latents {tuple(x_in.shape)} "
                             f"(B, T, 4, h, w), got {tuple(gesture.shape)}")
        if self.cfg.inputs == "concat":
            first = first_latent
            if latent_keep is not None:
                first = first * latent_keep.to(first)[:, None, None, None]
            inp = torch.cat([concat_first_frame(x_in, first), gesture.to(x_in.dtype)], dim=2)
        else:
            inp = gesture.to(x_in.dtype)
        emb = self.embed(c_noise, time_ids, b, t, context, context_mask)
        h = self.conv_in(inp.reshape(b * t, *inp.shape[2:]))
        h, skips = self.down(h, emb, context, context_mask, t)
        h = self.middle(h, emb, context, context_mask, t)
        return [z(s) for z, s in zip(self.zero_convs, skips)], self.mid_zero(h)


class GestureUNet(nn.Module):
    """The raw network F of a gesture model, for ``Precond``: the branch's residuals into the UNet."""

    def __init__(self, unet: VideoUNet, branch: GestureBranch):
        super().__init__()
        self.unet, self.branch = unet, branch

    def forward(self, x_in, c_noise, first_latent, context, time_ids, gesture, context_mask=None,
                branch_keep=None):
        if self.branch.pointer is not None:   # the look of "this", on every token the UNet reads
            context = context + self.branch.pointer(first_latent, gesture).to(context.dtype)[:, None]
        down, mid = self.branch(x_in, c_noise, first_latent, gesture, context, time_ids,
                                context_mask, branch_keep)
        return self.unet(concat_first_frame(x_in, first_latent), c_noise, context, time_ids,
                         down_residuals=down, mid_residual=mid, context_mask=context_mask)


class GestureVideoModel(nn.Module):
    """A trained video model (V or V+L) with a gesture branch: V+G or V+L+G.

    The base's conditioner and UNet are frozen (``requires_grad`` off); only ``branch`` trains, and
    with ``tune_unet`` a copy of the UNet beside it (the base keeps its own).
    ``denoise(x, sigma, first_latent, context, mask, gesture, branch_keep=None)`` is D(x; sigma)."""

    def __init__(self, base, cfg: BranchConfig | dict | None = None):
        super().__init__()
        cfg = cfg if isinstance(cfg, BranchConfig) else BranchConfig(**(cfg or {}))
        if base.settings.get("target", "latents") != "latents":
            raise ValueError("the gesture branch is built on a model that diffuses the latents "
                             "themselves (target 'latents')")
        base.requires_grad_(False)
        unet = base.denoiser.net.unet
        self.base_fingerprint = unet_fingerprint(unet)   # before any tuning: the UNet a checkpoint names
        if cfg.tune_unet:   # its own copy: a cached base model (sampling.default_model) stays as it was
            unet.last_locator = unet.last_track = None   # a forward's outputs, not weights (no deepcopy)
            unet = copy.deepcopy(unet).requires_grad_(True)
        self.conditioner = base.conditioner
        branch = GestureBranch(unet, cfg).requires_grad_(True)   # the copies of frozen weights train
        self.denoiser = Precond(GestureUNet(unet, branch), sigma_data=1.0, scaling="v")
        self.base_settings = copy.deepcopy(base.settings)
        self.settings = {**copy.deepcopy(base.settings), "gesture_branch": cfg.to_dict()}

    @property
    def mode(self) -> str:
        return self.settings["mode"]

    @property
    def target(self) -> str:
        return "latents"

    @property
    def unet(self) -> VideoUNet:
        return self.denoiser.net.unet

    @property
    def branch(self) -> GestureBranch:
        return self.denoiser.net.branch

    def to_target(self, latents):
        return latents

    def from_target(self, x, first_latent_clean):
        return x

    def time_ids(self, batch: int) -> torch.Tensor:
        from .model import VideoModel

        return VideoModel.time_ids(self, batch)

    def context(self, first_frames, prompts=None):
        return self.conditioner(first_frames, prompts if self.mode == "VL" else None)

    def denoise(self, x, sigma, first_latent, context, mask, gesture, branch_keep=None):
        return self.denoiser(x, sigma, first_latent=first_latent, context=context,
                             time_ids=self.time_ids(x.shape[0]), gesture=gesture,
                             context_mask=mask, branch_keep=branch_keep)


def unet_fingerprint(unet: VideoUNet) -> str:
    """sha256 (16 hex digits) of a UNet's weights in float32: the branch remembers the UNet it was
    trained beside, and refuses another one with the same configuration but other weights."""
    h = hashlib.sha256()
    for k, v in sorted(unet.state_dict().items()):
        h.update(k.encode())
        h.update(v.detach().float().cpu().contiguous().numpy().tobytes())
    return h.hexdigest()[:16]


@torch.no_grad()
def gesture_latents(autoencoder, images: torch.Tensor, frames: torch.Tensor, num_frames: int) -> torch.Tensor:
    """(B, 2, 3, H, W) gesture images in [0, 1] and their clip frames (B, 2) -> (B, T, 4, h, w)
    latents: each image encoded into its frame, zeros in every other frame."""
    if images.ndim != 5 or images.shape[1] != 2:
        raise ValueError(f"images must be (B, 2, 3, H, W): 'this' and 'there' per clip, got {tuple(images.shape)}")
    b = images.shape[0]
    z = autoencoder.encode(images.reshape(b * 2, *images.shape[2:]))
    z = z.reshape(b, 2, *z.shape[1:]).float()
    out = torch.zeros(b, num_frames, *z.shape[2:], dtype=z.dtype, device=z.device)
    rows = torch.arange(b)
    out[rows, frames[:, 0].long()] = z[:, 0]
    out[rows, frames[:, 1].long()] = z[:, 1]
    return out


def gesture_for_plan(autoencoder, model: GestureVideoModel, gesture, image_hw) -> torch.Tensor:
    """A user's gesture (pick_px, place_px) -> the (1, T, 4, h, w) latents a plan is sampled with,
    on the model's inference key frames."""
    from ttlib.data.gestures import check_gesture, gesture_clip

    pick, place = check_gesture(gesture, image_hw)
    cfg = model.settings["gesture_branch"]
    images, frames = gesture_clip(image_hw, pick, place, tuple(cfg["frames"]), model.settings["num_frames"],
                                  cfg.get("square_scale", 1.0))
    return gesture_latents(autoencoder, images[None], frames[None], model.settings["num_frames"])


# -- checkpoints ---------------------------------------------------------------------------------
def branch_provenance(model: GestureVideoModel, base_checkpoint) -> dict:
    from ttlib import config

    return {CHECKPOINT_KEY: {"video_model": model.base_settings,
                             "gesture_branch": model.settings["gesture_branch"],
                             "base_checkpoint": str(config.repo_relative(base_checkpoint)),
                             "base_fingerprint": model.base_fingerprint}}


BRANCH_PREFIX = "branch."
UNET_PREFIX = "unet."   # a tuned UNet (``tune_unet``) ships beside its branch


def load_gesture_model(path, base=None) -> GestureVideoModel:
    """A gesture model from a branch checkpoint, in eval mode. ``base``: the video model (or its
    checkpoint path) the branch goes beside; by default the one its provenance names. A base of
    another configuration, or with other weights, is refused with what to pass instead."""
    from pathlib import Path

    from ttlib import config
    from ttlib.train import load_checkpoint

    from .training import load_video_model

    ckpt = load_checkpoint(path)
    info = ckpt.get("config", {}).get(CHECKPOINT_KEY)
    if info is None:
        raise ValueError(f"{path} is not a gesture-branch checkpoint (no '{CHECKPOINT_KEY}' in its "
                         f"config); a plain video model loads with ttlib.vdm.training.load_video_model")
    if base is None or isinstance(base, (str, Path)):
        base_path = Path(base) if base is not None else config.REPO_ROOT / info["base_checkpoint"]
        if not base_path.exists():
            raise FileNotFoundError(f"the gesture branch {path} goes beside {base_path}, which does not "
                                    f"exist: pass base= the video model it was trained on")
        base = load_video_model(base_path)
    want = info["video_model"]
    diffs = [f"{k}: the branch was trained beside {want.get(k)!r}, this UNet has {base.settings.get(k)!r}"
             for k in sorted(set(want) | set(base.settings)) if want.get(k) != base.settings.get(k)]
    if diffs:
        raise ValueError(f"{path} is a gesture branch for a UNet of another configuration:\n  "
                         + "\n  ".join(diffs) + f"\npass base= the checkpoint it names: "
                         f"{info['base_checkpoint']}")
    fp = unet_fingerprint(base.denoiser.net.unet)
    if fp != info["base_fingerprint"]:
        raise ValueError(f"{path} was trained beside a UNet with other weights (fingerprint "
                         f"{info['base_fingerprint']}, this one {fp}): pass base= the checkpoint it "
                         f"names, {info['base_checkpoint']}, or retrain the branch")
    model = GestureVideoModel(base, info["gesture_branch"])
    state = ckpt["ema"] if ckpt.get("ema") is not None else ckpt["model"]
    model.branch.load_state_dict(_part(state, BRANCH_PREFIX, "denoiser.net.branch."))
    if model.settings["gesture_branch"].get("tune_unet"):
        model.unet.load_state_dict({k: v.float() for k, v in _part(state, UNET_PREFIX, "denoiser.net.unet.").items()})
    return model.eval().requires_grad_(False)


def _part(state: dict, shipped: str, run: str) -> dict:
    """One part's weights from a shipped checkpoint (keys ``shipped``...) or a training run's (the
    whole model: keys ``run``...), without the prefix."""
    got = {k[len(shipped):]: v for k, v in state.items() if k.startswith(shipped)}
    return got or {k[len(run):]: v for k, v in state.items() if k.startswith(run)}


def export_branch(run_ckpt, target, half: bool = True):
    """Ship a training run's gesture branch: its averaged weights alone (the UNet it goes beside is
    shipped on its own; a tuned UNet, ``tune_unet``, ships with it), large tensors in float16, with
    the run's provenance JSON beside it."""
    import shutil
    from pathlib import Path

    from ttlib.train import load_checkpoint, save_checkpoint

    run_ckpt, target = Path(run_ckpt), Path(target)
    ckpt = load_checkpoint(run_ckpt)
    state = ckpt["ema"] if ckpt.get("ema") is not None else ckpt["model"]
    branch = {BRANCH_PREFIX + k[len("denoiser.net.branch."):]: v for k, v in state.items()
              if k.startswith("denoiser.net.branch.")}
    if ckpt.get("config", {}).get(CHECKPOINT_KEY, {}).get("gesture_branch", {}).get("tune_unet"):
        branch.update({UNET_PREFIX + k[len("denoiser.net.unet."):]: v for k, v in state.items()
                       if k.startswith("denoiser.net.unet.")})
    if half:
        from ttlib.reproduce import half_weights

        branch = half_weights(branch)
    slim = {**ckpt, "model": branch, "ema": None, "optimizer": None}
    target.parent.mkdir(parents=True, exist_ok=True)
    save_checkpoint(target, slim)
    if run_ckpt.with_suffix(".json").exists():
        shutil.copyfile(run_ckpt.with_suffix(".json"), target.with_suffix(".json"))
    return target
