"""Training clips for the video model, cut from recorded episodes.

A clip is T frames of one episode, subsampled uniformly over the whole episode, so every clip shows
the whole task from the first frame to the result (This&That subsamples each demonstration to 14
frames; the course's default is 8):

    indices = round(linspace(0, L - 1, T))          first and last frame always included

With ``jitter`` the inner frames move at random within their share of the episode (the first and the
last stay put): one episode then yields many slightly different clips of the same motion, which a
few hundred episodes need.

Horizontal flips (p = 0.45, This&That's rate) double the scenes the model sees. A flip swaps the
image's left and right, so a prompt that says "left" or "right" would become false: those clips are
never flipped. "front" and "behind" run along the image's vertical axis and survive a flip.

The diffusion model works on latents, so the dataset encodes every frame once with the frozen
autoencoder (and the flipped frames of flippable episodes too) and keeps the latents; only the first
frame, which gets fresh noise augmentation in every batch, is encoded again per sample.
Encoding a few hundred episodes takes minutes on a CPU, and every stage encodes the same ones with
the same frozen autoencoder: with ``cache_dir`` the latents are kept on disk, one file per episode,
named by a fingerprint of the encoder's weights and of the episode's frames (a changed encoder or
a re-recorded episode gets a new file, never a stale one; a fine-tuned decoder reuses them).
"""
from __future__ import annotations

import hashlib
import re
from pathlib import Path

import numpy as np
import torch

from .autoencoder import encoder_fingerprint
from .frames import frames_to_tensor

FLIP_P = 0.45
_SIDE_WORDS = re.compile(r"\b(left|right)\b", re.IGNORECASE)


def clip_indices(length: int, num_frames: int, jitter: bool = False,
                 generator: torch.Generator | None = None) -> torch.Tensor:
    """T frame indices spread over an episode of ``length`` frames (first and last included)."""
    if num_frames < 2:
        raise ValueError(f"a clip needs at least 2 frames, got {num_frames}")
    if length < num_frames:
        raise ValueError(f"an episode of {length} frames is too short for a {num_frames}-frame clip")
    idx = torch.linspace(0, length - 1, num_frames)
    if jitter:  # move each inner index within +-half a gap; the ends stay
        gap = (length - 1) / (num_frames - 1)
        shift = (torch.rand(num_frames, generator=generator) - 0.5) * gap
        shift[0] = shift[-1] = 0.0
        idx = idx + shift
    idx = idx.round().long().clamp(0, length - 1)
    return torch.cummax(idx, 0).values   # never step backwards in time


def may_flip(prompt: str) -> bool:
    """False for prompts that name a side (left / right): a mirrored clip would contradict them."""
    return not _SIDE_WORDS.search(prompt or "")


@torch.no_grad()
def encode_frames(autoencoder, frames: torch.Tensor, batch_size: int = 64) -> torch.Tensor:
    """(L, 3, H, W) uint8 -> scaled latent means (L, 4, h, w), float16 to halve the memory."""
    out = [autoencoder.encode(frames[i:i + batch_size]).to(torch.float16)
           for i in range(0, len(frames), batch_size)]
    return torch.cat(out)


def frames_fingerprint(frames: torch.Tensor) -> str:
    return hashlib.sha256(frames.contiguous().numpy().tobytes()).hexdigest()[:16]


def cached_latents(autoencoder, frames: torch.Tensor, flippable: bool, cache_dir=None,
                   ae_key: str | None = None) -> tuple[torch.Tensor, torch.Tensor | None]:
    """(latents, flipped latents or None) of one episode's frames, from ``cache_dir`` when there."""
    path = None
    if cache_dir is not None:
        ae_key = ae_key or encoder_fingerprint(autoencoder)
        path = Path(cache_dir) / ae_key / f"{frames_fingerprint(frames)}_{int(flippable)}.pt"
        if path.is_file():
            stored = torch.load(path, weights_only=True)
            return stored["latents"], stored.get("flipped")
    lat = encode_frames(autoencoder, frames)
    flipped = encode_frames(autoencoder, frames.flip(-1)) if flippable else None
    if path is not None:
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_suffix(".tmp")
        torch.save({"latents": lat, "flipped": flipped}, tmp)
        tmp.replace(path)   # atomic: a run cut short never leaves half a file
    return lat, flipped


class ClipDataset:
    """``sample(batch, generator)`` -> a dict for :func:`ttlib.vdm.training.video_loss`:

    latents       (B, T, 4, h, w) float  the clip's frames in latent space (the diffusion target)
    first_frames  (B, 3, H, W) uint8     the clip's first frame (for the image token of the context)
    first_latent  (B, 4, h, w) float     the first frame noise-augmented (0.1) and encoded
    prompts       list of B strings      the instruction ("" for stage-0 motion clips)
    flipped       (B,) bool
    episodes      (B,) long            which episode each clip was cut from
    index         (B, T) long          the episode step of each clip frame
    points        (B, 2, 2) float        with ``points=True``: the picked block's start pixel and its
                                         goal, (x, y) in the clip's frames (flipped with them), for
                                         the locator's loss (``ttlib.vdm.locator``)
    track         (B, T, 2) float        with ``points=True``: the picked block's pixel in each of
                                         the clip's frames (flipped with them), for the track
    blocks        (B, T, N, 2) float     with ``points=True``: every block's pixel in each frame
                                         (flipped), for the block weights (``video_loss``)

    Episodes are drawn alike, or in proportion to ``episode_weights`` once set (e.g.
    :meth:`faint_pick_weights`).
    """

    def __init__(self, episodes: list, autoencoder, num_frames: int = 8, prompt_field: str = "prompt",
                 flip_p: float = FLIP_P, jitter: bool = True, noise_aug_strength: float = 0.1,
                 progress: bool = True, cache_dir=None, points: bool = False):
        from tqdm.auto import tqdm

        if not episodes:
            raise ValueError("ClipDataset needs at least one episode")
        if not 0.0 <= flip_p <= 1.0:
            raise ValueError(f"flip_p must be in [0, 1], got {flip_p}")
        self.autoencoder = autoencoder.eval().requires_grad_(False)
        self.num_frames, self.flip_p, self.jitter = int(num_frames), float(flip_p), bool(jitter)
        self.noise_aug_strength = float(noise_aug_strength)
        self.frames, self.latents, self.flipped_latents, self.prompts = [], [], [], []
        self.points = [] if points else None    # one (2, 2) tensor per episode: pick and goal pixels
        self.tracks = [] if points else None    # one (L, 2) tensor per episode: the picked block's pixels
        self.blocks = [] if points else None    # one (L, N, 2) tensor per episode: every block's pixels
        self.picks = [] if points else None     # the index of each episode's named block
        self.scenes = [] if points else None    # each episode's scene (a dict), for the twin weights
        self.episode_weights = None             # None: every episode as likely as the next
        ae_key = encoder_fingerprint(self.autoencoder) if cache_dir is not None else None
        for ep in tqdm(episodes, desc="encoding clips", disable=not progress, leave=False):
            frames = frames_to_tensor(np.asarray(_get(ep, "frames")))        # (L, 3, H, W) uint8
            prompt = _get(ep, prompt_field) or ""
            self.frames.append(frames)
            self.prompts.append(prompt)
            flippable = flip_p > 0 and may_flip(prompt)
            lat, flipped = cached_latents(self.autoencoder, frames, flippable, cache_dir, ae_key)
            self.latents.append(lat)
            self.flipped_latents.append(flipped)
            if points:
                self.points.append(task_points(ep))
                self.blocks.append(block_tracks(ep))
                self.picks.append(_pick(ep))
                self.scenes.append(_get(ep, "scene"))
                self.tracks.append(self.blocks[-1][:, self.picks[-1]])

    def __len__(self) -> int:
        return len(self.frames)

    def faint_pick_weights(self, power: float = 1.0) -> torch.Tensor:
        """Per-episode weights (N,) that draw the clips whose named block is faint more often: its
        contrast factor (``ttlib.vdm.model.contrast_emphasis`` on the episode's first frame; 1 for a
        bright block, up to 4 for a faint one) to the ``power``. Why: weighting the
        loss on a faint block's cells moves a plan too little when the clip is one in eight; drawing
        the clip more often gives it more of the steps. With power 2 (grey 41 % of the clips instead
        of 12 %) the plans aligned 8 of 11 grey scenes instead of 1, the others as before (54 of 64
        fresh validation scenes against 47). Needs ``points=True``."""
        from .model import contrast_emphasis

        if self.blocks is None:
            raise ValueError("faint_pick_weights needs the blocks' pixels: ClipDataset(points=True)")
        if power < 0:
            raise ValueError(f"power must be >= 0, got {power}")
        hw = tuple(self.frames[0].shape[-2:])
        out = []
        for e in range(len(self)):
            factor = contrast_emphasis(self.latents[e][:1].float(), self.blocks[e][:1], hw)[0]
            out.append(factor[int(self.picks[e])] ** float(power))
        return torch.stack(out)

    def twin_pick_weights(self, factor: float = 2.0) -> torch.Tensor:
        """Per-episode weights (N,): ``factor`` for a clip whose named block has a colour twin in its
        scene (the same colour, the other shape: ``ttlib.sim.tasks.colour_twin``), 1 for the others.
        Why: those are the prompts only the shape word can ground, and the shipped V+L
        aligned 5 of 14 of them on 64 test scenes against 47 of 50 for the rest. Needs
        ``points=True`` (it reads the episodes' picks)."""
        from ttlib.sim.scene import Scene
        from ttlib.sim.tasks import colour_twin

        if self.picks is None:
            raise ValueError("twin_pick_weights needs the episodes' picks: ClipDataset(points=True)")
        if factor <= 0:
            raise ValueError(f"factor must be > 0, got {factor}")
        twin = [colour_twin(Scene.from_dict(scene), int(pick)) is not None
                for scene, pick in zip(self.scenes, self.picks)]
        return torch.tensor([float(factor) if t else 1.0 for t in twin])

    def clip(self, e: int, flip: bool = False, generator: torch.Generator | None = None,
             jitter: bool | None = None) -> dict:
        """Clip of episode e: its frame indices, latents and frames (flipped if asked and allowed)."""
        jitter = self.jitter if jitter is None else jitter
        idx = clip_indices(len(self.frames[e]), self.num_frames, jitter, generator)
        flip = flip and self.flipped_latents[e] is not None
        lat = (self.flipped_latents[e] if flip else self.latents[e])[idx].float()
        frames = self.frames[e][idx]
        return {"index": idx, "latents": lat, "frames": frames.flip(-1) if flip else frames,
                "prompt": self.prompts[e], "flipped": flip}

    @torch.no_grad()
    def sample(self, batch_size: int, generator: torch.Generator | None = None) -> dict:
        if self.episode_weights is None:
            eps = torch.randint(0, len(self), (batch_size,), generator=generator)
        else:
            eps = torch.multinomial(self.episode_weights.float(), batch_size, replacement=True,
                                    generator=generator)
        flips = torch.rand(batch_size, generator=generator) < self.flip_p
        clips = [self.clip(int(e), bool(f), generator) for e, f in zip(eps, flips)]
        first = torch.stack([c["frames"][0] for c in clips])
        first_latent = self.autoencoder.encode(first, noise_aug_strength=self.noise_aug_strength,
                                               generator=generator)
        out = {"latents": torch.stack([c["latents"] for c in clips]), "first_frames": first,
               "first_latent": first_latent, "prompts": [c["prompt"] for c in clips],
               "flipped": torch.tensor([c["flipped"] for c in clips]),
               "episodes": eps, "index": torch.stack([c["index"] for c in clips])}
        if self.points is not None:
            from .locator import flip_points

            pts = torch.stack([self.points[int(e)] for e in eps])
            out["points"] = flip_points(pts, out["flipped"], first.shape[-1])
            track = torch.stack([self.tracks[int(e)][c["index"]] for e, c in zip(eps, clips)])
            out["track"] = flip_points(track, out["flipped"], first.shape[-1])
            blocks = torch.stack([self.blocks[int(e)][c["index"]] for e, c in zip(eps, clips)])
            b, t, n, _ = blocks.shape
            out["blocks"] = flip_points(blocks.reshape(b, t * n, 2), out["flipped"],
                                        first.shape[-1]).reshape(b, t, n, 2)
        return out


def task_points(episode) -> torch.Tensor:
    """(2, 2) float: the picked block's start pixel and its goal pixel, (x, y), of a recorded
    demonstration (its intent, as the alignment judge reads it)."""
    from ttlib.eval.alignment import intent_of

    intent = intent_of(episode)
    return torch.tensor([intent.pick_px, intent.goal_px], dtype=torch.float32)


def block_track(episode) -> torch.Tensor:
    """(L, 2) float: the picked block's centre in every frame of a recorded demonstration, (x, y)
    pixels, projected from the simulator's block poses with the episode's camera."""
    return block_tracks(episode)[:, _pick(episode)]


def block_tracks(episode) -> torch.Tensor:
    """(L, N, 2) float: every block's centre in every frame, (x, y) pixels, as :func:`block_track`."""
    from ttlib.sim.camera import Camera

    camera = Camera.from_dict(_get(episode, "camera"))
    centres = np.asarray(_get(episode, "block_poses"))[:, :, :3]                # (L, N, 3)
    px = np.asarray(camera.project(centres.reshape(-1, 3))).reshape(*centres.shape[:2], 2)
    return torch.tensor(px, dtype=torch.float32)


def _pick(episode) -> int:
    """The index of the block the episode's task picks."""
    from ttlib.sim.tasks import Task

    return int(Task.from_dict(_get(episode, "task")).pick)


def _get(ep, name):
    return ep[name] if isinstance(ep, dict) else getattr(ep, name)
