"""Showing frames in a notebook: a filmstrip (matplotlib) and a video player (an inline GIF).

The player is an animated GIF embedded in the page, so it plays in JupyterLab, in a static HTML
export and headless, with no ffmpeg and no widget state to save.
"""
from __future__ import annotations

import base64
import io

import numpy as np


def _check_frames(frames) -> np.ndarray:
    frames = np.asarray(frames)
    if frames.ndim != 4 or frames.shape[-1] != 3:
        raise ValueError(f"frames must be (T, H, W, 3), got shape {frames.shape}")
    if frames.dtype != np.uint8:
        if frames.min() < 0 or frames.max() > 1:
            raise ValueError("float frames must lie in [0, 1] (or pass uint8 frames)")
        frames = (frames * 255).round().astype(np.uint8)
    return frames


def gif_bytes(frames, fps: float = 10, scale: int = 3) -> bytes:
    """Encode (T, H, W, 3) frames as a looping GIF, each pixel ``scale`` x ``scale``."""
    from PIL import Image

    frames = _check_frames(frames)
    if scale > 1:
        frames = frames.repeat(scale, axis=1).repeat(scale, axis=2)
    images = [Image.fromarray(f) for f in frames]
    buf = io.BytesIO()
    images[0].save(buf, format="GIF", save_all=True, append_images=images[1:],
                   duration=int(round(1000 / fps)), loop=0)
    return buf.getvalue()


def video_html(frames, fps: float = 10, scale: int = 3, caption: str | None = None):
    """An inline player for a notebook: ``display(video_html(episode.frames))``."""
    from IPython.display import HTML

    data = base64.b64encode(gif_bytes(frames, fps, scale)).decode()
    cap = f"<figcaption style='font-size:90%'>{caption}</figcaption>" if caption else ""
    return HTML(f"<figure style='display:inline-block;margin:4px'><img src='data:image/gif;base64,{data}'/>"
                f"{cap}</figure>")


def videos_html(videos, captions=None, fps: float = 10, scale: int = 3):
    """Several players side by side."""
    from IPython.display import HTML

    captions = captions or [None] * len(videos)
    return HTML("".join(video_html(v, fps, scale, c).data for v, c in zip(videos, captions)))


def filmstrip(frames, indices=None, n: int = 8, points=None, titles=None, ax_size: float = 1.6):
    """Show ``n`` frames (or those at ``indices``) in a row.

    ``points``: ``{frame_index: [(x, y, colour), ...]}`` drawn as circles on those frames.
    """
    import matplotlib.pyplot as plt

    frames = _check_frames(frames)
    if indices is None:
        indices = np.linspace(0, len(frames) - 1, min(n, len(frames))).round().astype(int)
    indices = [int(i) for i in indices]
    fig, axes = plt.subplots(1, len(indices), figsize=(ax_size * 1.5 * len(indices), ax_size))
    axes = np.atleast_1d(axes)
    for k, (ax, i) in enumerate(zip(axes, indices)):
        ax.imshow(frames[i])
        for x, y, colour in (points or {}).get(i, []):
            ax.scatter([x], [y], s=60, facecolors="none", edgecolors=colour, linewidths=2)
        ax.set_title(titles[k] if titles else f"t = {i}", fontsize=8)
        ax.axis("off")
    fig.tight_layout()
    return fig
