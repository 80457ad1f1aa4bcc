"""SVD's added time ids and the noise augmentation one of them describes.

SVD is told three numbers besides the noise level: the clip's frame rate, a "motion bucket id"
(how much motion it should make) and the strength of the noise added to the conditioning frame.
Each is embedded sinusoidally and added to the time embedding (see ``unet.TimeEmbedding``).
This&That fixes the motion bucket at 200 and the noise augmentation at 0.1, in training and at
inference, so that every plan shows the whole task; the course does the same.
"""
from __future__ import annotations

import torch

FPS = 7
MOTION_BUCKET_ID = 200
NOISE_AUG_STRENGTH = 0.1


def make_time_ids(batch: int, fps: float = FPS, motion_bucket_id: float = MOTION_BUCKET_ID,
                  noise_aug_strength: float = NOISE_AUG_STRENGTH, device=None) -> torch.Tensor:
    """(batch, 3) float: [fps, motion bucket id, noise augmentation strength] on every row."""
    if batch < 1:
        raise ValueError(f"batch must be >= 1, got {batch}")
    if noise_aug_strength < 0:
        raise ValueError(f"noise_aug_strength must be >= 0, got {noise_aug_strength}")
    row = torch.tensor([float(fps), float(motion_bucket_id), float(noise_aug_strength)], device=device)
    return row.expand(batch, 3).clone()


def noise_augment(frames_pm1: torch.Tensor, strength: float,
                  generator: torch.Generator | None = None) -> torch.Tensor:
    """The conditioning frame plus Gaussian noise of std ``strength`` (frames in [-1, 1]).

    SVD adds it before encoding the frame to the latent it concatenates to the noisy input, so the
    model cannot simply copy fine pixels of the first frame into every frame. (SVD_Xtend draws the
    strength per clip from ln s ~ N(-3, 0.5); This&That fixes it at 0.1.)
    """
    if strength < 0:
        raise ValueError(f"strength must be >= 0, got {strength}")
    noise = torch.randn(frames_pm1.shape, generator=generator, dtype=frames_pm1.dtype,
                        device="cpu" if generator is not None else frames_pm1.device)
    return frames_pm1 + strength * noise.to(frames_pm1.device)
