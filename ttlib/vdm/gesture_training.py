"""Training the gesture branch (stage 2): clips with their two points, the loss, the run.

A training clip's gesture comes from its episode (``Episode.gesture``): "this" is the picked block's
pixel at the grasp, "there" its pixel at the release; the two points go on the clip frames nearest
the grasp and the release steps (``ttlib.data.gestures.key_frames``), so the branch also learns
*when* in the plan each point matters. At inference nobody knows those steps, so a plan puts the
points on the median key frames of the training clips (:func:`inference_key_frames`): the scripted
expert grasps and releases at similar shares of every episode, so the median is where a point
usually was.

Prompts: each clip takes its deictic prompt ("put this to there") with probability ``deictic_p``
and its regular prompt otherwise, so one V+L+G model serves both columns of the paper's Table 1.

The loss is the stage-1 loss (EDM with SVD's noise distribution, conditioning dropout 0.1), with
the loss weights the shipped V+L was trained with (motion, every block, the last frames more:
``ttlib.vdm.model``), because the same few latent cells decide whether the right block moved.
"""
from __future__ import annotations

from pathlib import Path

import torch

from ttlib.data.gestures import gesture_clip, key_frames

from .clips import ClipDataset, _get, clip_indices
from .controlnet import BranchConfig, GestureVideoModel, branch_provenance, gesture_latents


class GestureClipDataset(ClipDataset):
    """``ClipDataset(points=True)`` whose batches also carry ``gesture`` (B, T, 4, h, w) latents,
    ``gesture_points`` (B, 2, 2) pixels (flipped with the clip) and ``gesture_frames`` (B, 2)."""

    def __init__(self, episodes, autoencoder, deictic_p: float = 0.5, square_scale: float = 1.0,
                 gestures=None, **kwargs):
        if not 0.0 <= deictic_p <= 1.0:
            raise ValueError(f"deictic_p must be in [0, 1], got {deictic_p}")
        episodes = list(episodes)
        super().__init__(episodes, autoencoder, points=True, **kwargs)
        self.deictic_p, self.square_scale = float(deictic_p), float(square_scale)
        gestures = [_get(ep, "gesture") for ep in episodes] if gestures is None else list(gestures)
        if len(gestures) != len(episodes):
            raise ValueError(f"gestures needs one entry per episode ({len(episodes)}), got {len(gestures)}")
        self.gestures = [_checked_gesture(g, i) for i, g in enumerate(gestures)]
        self.deictic = [_get(ep, "deictic_prompt") or "" for ep in episodes]

    def key_frame_table(self) -> torch.Tensor:
        """(N, 2): each episode's key frames on its clip without jitter (for the inference frames)."""
        rows = []
        for e, g in enumerate(self.gestures):
            idx = clip_indices(len(self.frames[e]), self.num_frames)
            rows.append(key_frames(idx, g["pick_frame"], g["place_frame"]))
        return torch.tensor(rows)

    @torch.no_grad()
    def sample(self, batch_size: int, generator: torch.Generator | None = None) -> dict:
        out = super().sample(batch_size, generator)
        width = out["first_frames"].shape[-1]
        hw = tuple(out["first_frames"].shape[-2:])
        deictic = torch.rand(batch_size, generator=generator) < self.deictic_p
        images, frames, points = [], [], []
        for b in range(batch_size):
            e = int(out["episodes"][b])
            g = self.gestures[e]
            pick, place = list(g["pick_px"]), list(g["place_px"])
            if out["flipped"][b]:
                pick[0], place[0] = width - 1 - pick[0], width - 1 - place[0]
            ij = key_frames(out["index"][b], g["pick_frame"], g["place_frame"])
            im, fr = gesture_clip(hw, pick, place, ij, self.num_frames, self.square_scale)
            images.append(im)
            frames.append(fr)
            points.append(torch.tensor([pick, place], dtype=torch.float32))
            if deictic[b] and self.deictic[e]:
                out["prompts"][b] = self.deictic[e]
        out["gesture_frames"] = torch.stack(frames)
        out["gesture_points"] = torch.stack(points)
        out["gesture"] = gesture_latents(self.autoencoder, torch.stack(images), out["gesture_frames"],
                                         self.num_frames)
        return out


def _checked_gesture(g, i: int) -> dict:
    need = ("pick_px", "place_px", "pick_frame", "place_frame")
    if not isinstance(g, dict) or any(g.get(k) is None for k in need):
        raise ValueError(f"episode {i} has no complete gesture ({need}): an episode without a grasp and "
                         f"a release cannot train the branch; leave it out")
    return g


def inference_key_frames(table: torch.Tensor) -> tuple[int, int]:
    """The median key frames of a dataset's clips (``GestureClipDataset.key_frame_table``), kept in
    order: the frames a plan's two points go on."""
    i, j = (int(v) for v in table.float().median(dim=0).values.round())
    if j <= i:
        j = i + 1
    return i, j


def gesture_loss(model, batch: dict, cond_dropout: float = 0.1, motion_weight: float = 0.0,
                 block_weight: float = 0.0, block_weight_all: bool = False,
                 end_weight: float = 0.0, locator_weight: float = 0.0, track_weight: float = 0.0,
                 locator_clips: int = 0) -> tuple[torch.Tensor, dict]:
    """The EDM loss of a gesture model on one batch of :class:`GestureClipDataset`.

    As ``ttlib.vdm.model.video_loss``: ln sigma ~ N(0.7, 1.6^2), weight 1 / c_out^2, conditioning
    dropout (the dropped clips lose the context and / or the first-frame latent, for the UNet and
    the branch alike, as guidance's unconditional branch does at sampling), and the optional cell
    weights. Besides, each clip's first-frame latent is masked on the branch side with probability
    ``latent_mask_p`` (the branch's config). The gesture itself is never dropped: a gesture model
    is always given one.

    locator_weight / track_weight > 0 add the UNet's locator losses (``ttlib.vdm.model.
    locator_terms``), read on the UNet's features *with* the branch's residuals: with the deictic
    prompt only the gesture can say which block moves, where it goes and where it is in every frame,
    so these losses ask the branch for exactly that. ``locator_clips`` = k: the batch's last k clips
    are noised at sigma 20-80 (where the frames say nothing), never dropped, and the locator's
    losses read them alone (k = 0: every clip that kept its conditioning); they count in the
    diffusion loss too."""
    from ttlib.diffusion.noise import sample_log_normal_sigmas
    from ttlib.diffusion.precond import edm_loss

    from .model import P_MEAN, P_STD, cell_weights, dropout_but_locator, locator_sigmas, locator_terms

    net = getattr(model, "module", model)
    x0 = batch["latents"].float()
    b = x0.shape[0]
    k = int(locator_clips) if (locator_weight or track_weight) else 0
    if not 0 <= k < b:
        raise ValueError(f"locator_clips must be in [0, {b}) for a batch of {b} clips, got {locator_clips}")
    sigmas = locator_sigmas(sample_log_normal_sigmas(b, P_MEAN, P_STD, device=x0.device), k)
    context, mask = net.context(batch["first_frames"], batch["prompts"])
    context, mask, first_latent, keep_loc = dropout_but_locator(context, mask, batch["first_latent"].float(),
                                                                cond_dropout, k)
    p = float(net.settings["gesture_branch"]["latent_mask_p"])
    keep = (torch.rand(b) >= p).to(x0.device) if p else None
    cells = cell_weights(batch, x0, motion_weight, block_weight, block_weight_all, end_weight)
    gesture = batch["gesture"].float()
    loss = edm_loss(lambda x, s: net.denoise(x, s, first_latent, context, mask, gesture, keep), x0, sigmas,
                    weight=net.denoiser.loss_weight, element_weight=cells)
    extra, info = locator_terms(net.unet, batch, x0.shape[-2:], keep_loc, locator_weight, track_weight)
    info["sigma_median"] = float(sigmas.median())
    return loss + extra, info


def gesture_demonstrations(profile_name: str | None = None) -> list:
    """The demonstrations the gesture branch trains on: the profile's ``vdm.gesture.data`` folders
    under runs/data, in-distribution episodes (FileNotFoundError naming the stage that records one)."""
    from ttlib import config
    from ttlib.config import profile_dict
    from ttlib.data.episodes import load_folder

    episodes = []
    for d in profile_dict(profile_name)["vdm"]["gesture"]["data"]:
        folder = config.RUNS / "data" / d
        if not folder.is_dir():
            raise FileNotFoundError(f"the gesture branch trains on runs/data/{d}, which is not there: "
                                    f"run `python -m ttlib reproduce --stages record_{d}` first")
        episodes.extend(load_folder(folder, ood=False))
    return episodes


# The profile's recipes (the phase lists, the ablations' budget) are not this run's settings: a run
# keeps resuming when a later phase is added to its recipe.
RECIPE_KEYS = ("phases", "phases_V", "reduced")


def train_gesture_branch(base_checkpoint, episodes, autoencoder, run_dir=None, settings: dict | None = None,
                         branch: dict | None = None, steps: int | None = None, profile_name: str | None = None,
                         progress: bool = True, cache_dir="auto", seed: int = 0, gestures=None,
                         base_model=None, init=None):
    """Train a gesture branch beside the video model of ``base_checkpoint`` (V: V+G; V+L: V+L+G)
    with ``ttlib.train.fit``; returns fit's TrainResult (resumes from run_dir's checkpoint).

    episodes: demonstrations (a folder or a list, each with its gesture). settings: replace the
    profile's ``vdm.gesture`` training settings (steps, batch_size, lr, warmup_steps, schedule,
    ema_decay, ckpt_every, deictic_p, motion_weight, block_weight, block_weight_all, end_weight,
    locator_weight, track_weight, locator_clips, schedule_steps).
    branch: BranchConfig fields (inputs, conv_in_init, latent_mask_p, square_scale, tune_unet,
    pointer); a later phase may add the pointer (it starts at zero); the inference
    key frames are measured on the episodes. gestures: one gesture dict per episode to train on
    instead of the recorded ones (e.g. automatic labels, notebook 04). base_model: a loaded base
    instead of reading ``base_checkpoint`` (tests). init: a gesture-branch checkpoint (a run's or a
    shipped one) whose branch weights start this run: a later phase of the recipe."""
    from ttlib import config
    from ttlib.config import profile_dict
    from ttlib.train import TrainConfig, fit

    from .training import _episodes, load_video_model

    v = profile_dict(profile_name)["vdm"]
    s = {k: val for k, val in {**v["gesture"], **(settings or {})}.items() if k not in RECIPE_KEYS}
    base = base_model if base_model is not None else load_video_model(base_checkpoint)
    bcfg = {k: s[k] for k in ("inputs", "conv_in_init", "latent_mask_p", "square_scale", "tune_unet", "pointer") if k in s}
    bcfg.update(branch or {})
    if cache_dir == "auto":
        cache_dir = Path(run_dir).parent / "latent_cache" if run_dir is not None else None
    eps = _episodes(episodes)
    data = GestureClipDataset(eps, autoencoder, deictic_p=float(s.get("deictic_p", 0.5)),
                              square_scale=float(bcfg.get("square_scale", 1.0)), gestures=gestures,
                              num_frames=base.settings["num_frames"], flip_p=0.45, noise_aug_strength=v["noise_aug_strength"],
                              progress=progress, cache_dir=cache_dir)
    bcfg["frames"] = inference_key_frames(data.key_frame_table())
    model = GestureVideoModel(base, BranchConfig(**bcfg))
    if init is not None:   # a later phase starts from the last one's branch
        from .controlnet import load_gesture_model

        start = load_gesture_model(init, base=base)
        try:
            missing, unexpected = model.branch.load_state_dict(start.branch.state_dict(), strict=False)
        except RuntimeError as err:   # a weight of another shape
            missing, unexpected = [str(err).splitlines()[0]], []
        if unexpected or any(not k.startswith("pointer.") for k in missing):
            raise ValueError(f"{init}'s branch does not fit this one (missing {missing}, unexpected "
                             f"{unexpected}); only a pointer may be new in a later phase")
        if model.settings["gesture_branch"]["tune_unet"]:   # a tuned UNet goes on from its last phase
            model.unet.load_state_dict(start.unet.state_dict())
    tcfg = TrainConfig(steps=steps or s["steps"], batch_size=s["batch_size"], lr=s["lr"],
                       warmup_steps=s.get("warmup_steps", 100), schedule=s.get("schedule", "cosine"),
                       schedule_steps=s.get("schedule_steps"),
                       grad_clip=1.0, ckpt_every=s.get("ckpt_every", 200), seed=seed,
                       ema_decay=s.get("ema_decay"), desc=f"gesture branch ({base.settings['mode']}+G)",
                       progress=progress, log_every=10)
    provenance = {**branch_provenance(model, base_checkpoint if base_checkpoint is not None else "given"),
                  "clips": len(data), "stage": "stage2",
                  "init": None if init is None else str(config.repo_relative(init)),
                  "training": {k: s[k] for k in sorted(s) if k not in ("data",)}}
    drop = float(v.get("cond_dropout", 0.1))
    weights = (float(s.get("motion_weight", 0.0)), float(s.get("block_weight", 0.0)),
               bool(s.get("block_weight_all", False)), float(s.get("end_weight", 0.0)),
               float(s.get("locator_weight", 0.0)), float(s.get("track_weight", 0.0)),
               int(s.get("locator_clips", 0)))
    return fit(model, lambda m, batch: gesture_loss(m, batch, drop, *weights), data.sample, tcfg,
               run_dir=run_dir, config=provenance)
