"""Imagining a plan: from the live frame (and a prompt) to T frames of video.

    x_N ~ N(0, sigma_max^2)            noise in latent space, (1, T, 4, h, w)
    EDM Heun from sigma_max to 0       every evaluation guided:
        D = D_uncond + w_t (D_cond - D_uncond),   w_t rising from 1 (first frame) to 3 (last frame)
    frames = decode(x_0)               (+ z_0, the first frame's latent, for a "residual" model)
    keep_still (where the profile names it): cells that still show the first frame are put onto it,
                                       and the detail the decoder lost there is restored (ttlib.vdm.still)

The conditional branch sees the context (text tokens ; image token) and the first frame's latent;
the unconditional one sees the null context and a zero latent, the same inputs the conditioning
dropout of training taught it. Both branches run as one batch of 2. The first frame of the output is
the given frame itself (SVD regenerates it; a plan starts where the robot is).
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
import torch

from ttlib.diffusion.guidance import guidance_ramp, guided
from ttlib.diffusion.noise import karras_sigmas
from ttlib.diffusion.samplers import EDM_CHURN_WINDOW, heun_sample

from .frames import to_uint8

SIGMA_MIN, SIGMA_MAX = 0.002, 80.0


def check_first_frame(first_frame, image_hw) -> torch.Tensor:
    """(H, W, 3) uint8, as the camera gives it -> (1, 3, H, W) uint8; a clear error otherwise."""
    a = first_frame.numpy() if isinstance(first_frame, torch.Tensor) else np.asarray(first_frame)
    h, w = image_hw
    if a.dtype != np.uint8:
        raise ValueError(f"first_frame must be uint8 (H, W, 3) = ({h}, {w}, 3), as the camera gives "
                         f"it; got dtype {a.dtype}")
    if a.shape != (h, w, 3):
        raise ValueError(f"first_frame must be ({h}, {w}, 3) uint8 (the model's frame size), got "
                         f"shape {a.shape}")
    return torch.from_numpy(np.ascontiguousarray(a)).permute(2, 0, 1)[None]


@torch.no_grad()
def generate(first_frame, prompt: str | None = None, steps: int = 25, seed: int = 0,
             guidance: tuple[float, float] = (1.0, 3.0), model=None, autoencoder=None,
             gesture=None, return_latents: bool = False, progress: bool = False,
             guidance_drop: str | None = None, keep_still=None, churn=None):
    """A video plan: uint8 frames (T, H, W, 3), frame 0 the given one.

    first_frame: (H, W, 3) uint8. prompt: the instruction (required by a V+L model, ignored by V).
    steps: Heun steps (2 * steps - 1 network evaluations, each on a batch of 2 for guidance).
    guidance: the scale at the first and at the last frame (linear ramp in between).
    model / autoencoder: loaded models (default: the shipped laptop checkpoints).
    gesture: (pick_px, place_px), two (x, y) pixels of the first frame, for a gesture model (V+G,
        V+L+G: notebook 03); it goes on the model's inference key frames and reaches both halves of
        guidance. With model=None a gesture picks the shipped V+L+G model, no gesture the V+L one.
    guidance_drop: what guidance's unconditional branch lacks: "all" (SVD's rule: the context and
        the first-frame latent) or "context" (the context only, the first frame's latent kept), so
        that guidance amplifies what the prompt and the image token add, not the first frame.
        Training drops the context alone for 10 % of clips, so both branches are ones it has seen.
        None: the profile's ``vdm.sampler.guidance_drop`` ("all" where it names none).
    keep_still: the static-camera prior (``ttlib.vdm.still.keep_still``): a dict
        {"kappa": k, "tau": t}, a number (kappa, tau 0.1), or False for the plain decoding.
        None: the profile's ``vdm.sampler.keep_still`` (off where it names none).
    churn: EDM's stochastic Heun (Algorithm 2): a number (S_churn, in EDM's window sigma 0.05..50,
        S_noise 1) or a dict of heun_sample's s_churn, s_tmin, s_tmax, s_noise; 0 or False: the
        deterministic sampler. None: the profile's ``vdm.sampler.churn`` (0 where it names none).
    return_latents: also return the latents the sampler drew, (1, T, C, h, w), before keep_still.
    """
    if model is None:
        model = default_model("vdm_VLG" if gesture is not None else "vdm_VL")
    autoencoder = autoencoder or default_autoencoder()
    s = model.settings
    first = check_first_frame(first_frame, s["image_hw"])
    if model.mode == "VL" and (not isinstance(prompt, str) or not prompt.strip()):
        raise ValueError("this is a vision + language model: give a non-empty prompt, e.g. "
                         "'put the red cube behind the blue cylinder' (or, with a gesture, 'put this there')")
    has_branch = "gesture_branch" in s
    if gesture is not None and not has_branch:
        raise ValueError("this video model has no gesture branch, so it cannot read a gesture: pass "
                         "model=default_model('vdm_VLG') (or 'vdm_VG'), or leave gesture=None")
    if gesture is None and has_branch:
        raise ValueError("this is a gesture model: give gesture=(pick_px, place_px), two (x, y) pixels of "
                         "the first frame, 'this' (what to pick) then 'there' (where it goes)")
    if steps < 1:
        raise ValueError(f"steps must be >= 1, got {steps}")
    if guidance_drop is None:
        from ttlib import config

        guidance_drop = config.profile_dict()["vdm"]["sampler"].get("guidance_drop", "all")
    if guidance_drop not in ("all", "context"):
        raise ValueError(f"guidance_drop must be 'all' or 'context', got {guidance_drop!r}")
    still = still_settings(keep_still)
    stochastic = churn_settings(churn)
    dev = next(model.parameters()).device
    T = s["num_frames"]
    gest2 = None
    if has_branch:   # the same gesture on both halves: guidance amplifies the prompt and the image
        from .controlnet import gesture_for_plan

        gest2 = gesture_for_plan(autoencoder, model, gesture, s["image_hw"]).to(dev).repeat(2, 1, 1, 1, 1)
    g = torch.Generator().manual_seed(int(seed))
    first_latent = autoencoder.encode(first, noise_aug_strength=s["noise_aug_strength"], generator=g)
    context, mask = model.context(first, [prompt] if model.mode == "VL" else None)
    null_ctx, null_mask = model.conditioner.null_context(1, dev)
    ctx2, mask2 = torch.cat([context, null_ctx]), torch.cat([mask, null_mask])
    null_latent = torch.zeros_like(first_latent) if guidance_drop == "all" else first_latent
    lat2 = torch.cat([first_latent, null_latent]).to(dev)
    scale = guidance_ramp(T, *guidance).to(dev)

    def denoiser(x, sigma):
        extra = () if gest2 is None else (gest2,)
        d = model.denoise(x.repeat(2, 1, 1, 1, 1), sigma, lat2, ctx2, mask2, *extra)
        return guided(d[:1], d[1:], scale, frame_axis=1)

    c, (h, w) = autoencoder.cfg.latent_channels, autoencoder.cfg.latent_hw
    sigmas = karras_sigmas(steps, SIGMA_MIN, SIGMA_MAX)
    x = torch.randn(1, T, c, h, w, generator=g).to(dev) * sigmas[0]
    latents = heun_sample(denoiser, x, sigmas, progress=progress, generator=g, **stochastic)
    if model.target == "residual":   # add the first frame's (clean) latent back
        latents = model.from_target(latents, autoencoder.encode(first).to(dev))
    out = decode_plan(latents, first, autoencoder, still)
    return (out, latents) if return_latents else out


@torch.no_grad()
def decode_plan(latents: torch.Tensor, first: torch.Tensor, autoencoder, still: dict | None) -> np.ndarray:
    """The sampler's latents (1, T, C, h, w) -> the plan (T, H, W, 3) uint8, frame 0 the live frame
    ``first`` ((1, 3, H, W) uint8); ``still``: keep_still's settings (``still_settings``) or None."""
    if still is None:
        frames = to_uint8(autoencoder.decode(latents[0]))        # (T, 3, H, W)
    else:
        from .still import keep_still

        frames = to_uint8(keep_still(latents[0], first.to(latents.device), autoencoder, **still))
    frames[0] = first[0]
    return frames.permute(0, 2, 3, 1).cpu().numpy()


def churn_settings(churn) -> dict:
    """generate's ``churn`` -> heun_sample's keyword arguments ({} for the deterministic sampler)."""
    if churn is None:
        from ttlib import config

        churn = config.profile_dict()["vdm"]["sampler"].get("churn") or 0
    if churn is False:
        return {}
    if churn is True:
        raise ValueError("churn=True names no amount: give S_churn as a number, e.g. churn=3, or False")
    if isinstance(churn, (int, float)):
        if churn == 0:
            return {}
        churn = {"s_churn": float(churn)}
    if not isinstance(churn, dict) or "s_churn" not in churn or set(churn) - {"s_churn", *EDM_CHURN_WINDOW}:
        raise ValueError(f"churn must be False, a number (S_churn) or a dict with 's_churn' and optionally "
                         f"'s_tmin', 's_tmax', 's_noise', got {churn!r}")
    out = {**EDM_CHURN_WINDOW, **{k: float(v) for k, v in churn.items()}}
    if out["s_churn"] < 0 or out["s_noise"] < 0 or out["s_tmin"] > out["s_tmax"]:
        raise ValueError(f"churn needs s_churn >= 0, s_noise >= 0 and s_tmin <= s_tmax, got {out}")
    return out


def still_settings(keep_still) -> dict | None:
    """generate's ``keep_still`` -> {"kappa": k, "tau": t} or None (off); None asks the profile."""
    if keep_still is None:
        from ttlib import config

        keep_still = config.profile_dict()["vdm"]["sampler"].get("keep_still") or False
    if keep_still is False or keep_still == 0:
        return None
    if isinstance(keep_still, bool):
        raise ValueError("keep_still=True names no kappa: give {'kappa': 0.5, 'tau': 0.1}, a number "
                         "(kappa), or False")
    if isinstance(keep_still, (int, float)):
        keep_still = {"kappa": float(keep_still)}
    if not isinstance(keep_still, dict) or set(keep_still) - {"kappa", "tau"} or "kappa" not in keep_still:
        raise ValueError(f"keep_still must be False, a number (kappa) or a dict with 'kappa' and "
                         f"optionally 'tau', got {keep_still!r}")
    out = {"kappa": float(keep_still["kappa"]), "tau": keep_still.get("tau", 0.1)}
    if out["kappa"] <= 0 or (out["tau"] is not None and out["tau"] <= 0):
        raise ValueError(f"keep_still's kappa and tau must be > 0, got {out}")
    return out


# -- the shipped checkpoints --------------------------------------------------------------------
GESTURE_MODELS = {"vdm_VG": "vdm_V", "vdm_VLG": "vdm_VL"}   # a gesture branch and the UNet it joins


def checkpoint_path(name: str) -> Path:
    """data_samples/checkpoints/<name>/checkpoint.pt (vdm_autoencoder, vdm_stage0, vdm_V, vdm_VL,
    and the gesture branches vdm_VG, vdm_VLG)."""
    from ttlib import config

    path = config.DATA_SAMPLES / "checkpoints" / name / "checkpoint.pt"
    if not path.exists():
        stage = f"train_{name}" if name in GESTURE_MODELS or name in ("vdm_V", "vdm_VL") else "train_vdm_autoencoder"
        raise FileNotFoundError(f"{path} does not exist: train it with `python -m ttlib reproduce "
                                f"--stages {stage}` (or pass model=/autoencoder= yourself)")
    return path


_CACHE: dict = {}


def default_model(name: str = "vdm_VL"):
    """A shipped video model, loaded once: vdm_V, vdm_VL, or a gesture model vdm_VG / vdm_VLG (its
    branch beside the shipped UNet it was trained with)."""
    from .training import load_video_model

    if name not in _CACHE:
        if name in GESTURE_MODELS:
            from .controlnet import load_gesture_model

            _CACHE[name] = load_gesture_model(checkpoint_path(name), base=default_model(GESTURE_MODELS[name]))
        else:
            _CACHE[name] = load_video_model(checkpoint_path(name))
    return _CACHE[name]


def default_autoencoder():
    from .training import load_autoencoder

    if "ae" not in _CACHE:
        _CACHE["ae"] = load_autoencoder(checkpoint_path("vdm_autoencoder"))
    return _CACHE["ae"]
