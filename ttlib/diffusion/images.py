"""Tabletop frames as training images for the small image denoiser of notebook 01."""
from __future__ import annotations

import numpy as np
import torch


def frames_to_tensor(frames: np.ndarray, hw: tuple[int, int] | None = None) -> torch.Tensor:
    """uint8 frames (N, H, W, 3) -> float (N, 3, h, w) in [-1, 1], resized (area averaging) to hw."""
    frames = np.asarray(frames)
    if frames.ndim != 4 or frames.shape[-1] != 3 or frames.dtype != np.uint8:
        raise ValueError(f"frames must be uint8 of shape (N, H, W, 3), got {frames.dtype} "
                         f"{frames.shape}")
    x = torch.from_numpy(frames).permute(0, 3, 1, 2).float() / 127.5 - 1
    if hw is not None and tuple(hw) != tuple(x.shape[-2:]):
        x = torch.nn.functional.interpolate(x, size=tuple(hw), mode="area")
    return x


def tensor_to_images(x: torch.Tensor) -> np.ndarray:
    """float (N, 3, H, W) in [-1, 1] -> uint8 (N, H, W, 3) for plotting."""
    return ((x.detach().float().clamp(-1, 1) + 1) * 127.5).round().byte().permute(0, 2, 3, 1).numpy()


def load_tabletop_frames(hw: tuple[int, int] | None = None, episodes: int | None = None,
                         every: int = 1, folder=None) -> torch.Tensor:
    """Frames of the shipped sample episodes (``data_samples/episodes``) as (N, 3, h, w) in [-1, 1].

    episodes: how many episodes to read (all when None); every: keep every k-th frame (neighbouring
    frames are nearly identical). Raises FileNotFoundError saying how to make the episodes.
    """
    try:
        from ttlib.data import episodes as ep_io
    except ImportError as err:  # the data stage is not installed in this checkout
        raise FileNotFoundError(f"ttlib.data.episodes cannot be imported ({err}); the tabletop "
                                "frames come from the sample episodes of notebook 00") from err
    folder = folder or ep_io.sample_episodes_dir()
    try:
        eps = ep_io.load_folder(folder, limit=episodes)
    except FileNotFoundError as err:
        raise FileNotFoundError(f"no sample episodes to take tabletop frames from ({err}). They "
                                f"ship in data_samples/episodes; record them with "
                                f"`python -m ttlib data record` (see notebook 00).") from err
    if not eps:
        raise FileNotFoundError(f"{folder} lists no episodes")
    if int(every) != every or every < 1:
        raise ValueError(f"every must be a positive integer, got {every!r}")
    frames = np.concatenate([e.frames[::every] for e in eps])
    return frames_to_tensor(frames, hw)
