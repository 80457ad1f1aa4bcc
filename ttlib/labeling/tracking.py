"""Following the released object from the release frame until it rests (OpenCV optical flow).

The paper tracks the object with TrackAnything because a block let go in mid-air lands somewhere
else. Here the object is small (10 to 13 px at 64 x 96), the hand that held it leaves upwards, and
at the release the arm may still hide it, so the tracker follows points *on the object* with
pyramidal Lucas-Kanade (``cv2.calcOpticalFlowPyrLK``) and moves by their median:

1. the object is the connected region of its colour (read where it is seen whole: the pipeline
   reads it at the pick point in the first frame, before the arm arrives) that comes within
   ``radius`` px of the tracked point;
2. the points followed are that region's lower edge: a block of flat colour shows motion only at
   its edges (inside, Lucas-Kanade sees no texture), and the hand above it never covers the lower
   one. Measured from the recorded release point on the 30 in-distribution validation episodes
   (seeds 1050000-1050029; the 30 OOD ones in brackets), the median distance of the track's end
   to the block's resting centre: lower edge 0.63 px (0.73), every pixel of the object 1.50 px
   (1.60), not moving at all 0.73 px (0.80): the upper pixels go up with the hand;
3. each step the points are flowed forwards and backwards; those whose round trip misses by more
   than ``fb_max`` px are dropped, the object moves by the median flow of the rest, and the points
   are picked again on the new frame. Where the arm hides the object the track holds its place;
4. it is at **rest** once its motion stays below ``rest_px`` for ``rest_frames`` steps in a row;
   the track is **lost** when no pixels of the object's colour are near it at the end of the video,
   or when it never comes to rest.

The frames are upsampled ``scale`` times (bilinear) first: at 64 x 96 a block is too small for
Lucas-Kanade's window, and the upsampling lets the window sit on the block's edge.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass
class Track:
    """Where the object was in each frame from ``start`` on; ``rest`` (a frame index) and ``end_px``
    say where it came to rest; ``lost`` with ``reason`` when the track cannot be trusted."""
    start: int
    points: np.ndarray                      # (n, 2) px, frames start .. start + n - 1
    alive: list = field(default_factory=list)   # the object's pixels followed in each frame
    rest: int | None = None
    lost: bool = False
    reason: str | None = None

    @property
    def end_px(self) -> tuple[float, float]:
        return tuple(float(v) for v in self.points[-1])

    @property
    def moved_px(self) -> float:
        """How far the object went between the release and the end of the track."""
        return float(np.linalg.norm(self.points[-1] - self.points[0]))


@dataclass
class TrackSettings:
    radius: float = 2.0       # px: the object's pixels must come this close to the start point
    reach: float = 8.0        # px: and lie this close to it (a block spans 10 to 13 px at 64 x 96)
    seeds: str = "edge"       # "edge": the silhouette's lower edge; "all": every object pixel
    colour_tol: float = 40.0  # RGB distance (0..441) from the object's colour to count as object
    scale: int = 4            # upsampling before optical flow
    win: int = 11             # Lucas-Kanade window at the upsampled size
    fb_max: float = 0.25      # forward-backward error allowed, px at the video's size
    min_points: int = 3
    rest_px: float = 0.05     # per-frame motion below which the object is still
    rest_frames: int = 3


def _object_colour(frame: np.ndarray, xy) -> np.ndarray:
    """The median colour of the 3 x 3 pixels at ``xy``."""
    h, w = frame.shape[:2]
    x, y = int(round(xy[0])), int(round(xy[1]))
    patch = frame[max(0, y - 1):min(h, y + 2), max(0, x - 1):min(w, x + 2)].reshape(-1, 3)
    return np.median(patch.astype(float), axis=0)


def object_mask(frame: np.ndarray, xy, colour, settings: "TrackSettings") -> np.ndarray:
    """(H, W) bool: the pixels of the object's colour connected to ``xy`` (within ``reach`` px)."""
    import cv2

    h, w = frame.shape[:2]
    close = (np.linalg.norm(frame.astype(float) - colour, axis=-1) <= settings.colour_tol).astype(np.uint8)
    n, labels = cv2.connectedComponents(close, connectivity=4)
    ys, xs = np.mgrid[0:h, 0:w]
    d2 = (xs - xy[0]) ** 2 + (ys - xy[1]) ** 2
    near = (d2 <= settings.radius ** 2) & (close > 0)
    if not near.any():
        return np.zeros((h, w), bool)
    label = labels[near][np.argmin(d2[near])]
    return (labels == label) & (d2 <= settings.reach ** 2)


def seed_points(frame: np.ndarray, xy, colour, settings: "TrackSettings") -> np.ndarray:
    """Where to measure the object's motion, (n, 2) px: its silhouette's lower edge (the pixels of
    the object whose pixel below is not the object), the one part of a block of flat colour that
    shows a vertical move and that the hand above it never covers; all of its pixels when the edge
    has fewer than ``min_points``."""
    mask = object_mask(frame, xy, colour, settings)
    if settings.seeds == "edge":
        below = np.zeros_like(mask)
        below[:-1] = mask[1:]
        edge = mask & ~below & (np.arange(mask.shape[0])[:, None] >= xy[1])
        ys, xs = np.nonzero(edge)
    else:
        ys, xs = np.nonzero(mask)
    if len(xs) < settings.min_points:
        ys, xs = np.nonzero(mask)
    return np.stack([xs, ys], 1).astype(np.float32)


def track_object(frames, start: int, start_px, colour=None,
                 settings: TrackSettings | None = None) -> Track:
    """Track the object at ``start_px`` in ``frames[start]`` to the end of the video.

    ``colour`` (RGB): the object's colour, best read where the object is seen whole (the pipeline
    reads it at the pick point in the first frame, before the arm arrives); by default the colour
    at ``start_px``. Where the arm hides the object, the track holds its place until it reappears.
    """
    import cv2

    s = settings or TrackSettings()
    frames = np.asarray(frames)
    if frames.ndim != 4 or frames.shape[-1] != 3:
        raise ValueError(f"frames must be (L, H, W, 3) RGB, got shape {frames.shape}")
    if not 0 <= start < len(frames):
        raise ValueError(f"start frame {start} is outside the video's {len(frames)} frames")
    h, w = frames.shape[1:3]
    pos = np.asarray(start_px, dtype=np.float64)
    colour = _object_colour(frames[start], pos) if colour is None else np.asarray(colour, float)
    pts = seed_points(frames[start], pos, colour, s)
    track = Track(start=start, points=pos[None].copy(), alive=[len(pts)])

    def up(f):
        g = cv2.cvtColor(np.ascontiguousarray(f), cv2.COLOR_RGB2GRAY)
        return cv2.resize(g, (w * s.scale, h * s.scale), interpolation=cv2.INTER_LINEAR)

    to_big = lambda p: ((p + 0.5) * s.scale - 0.5).astype(np.float32).reshape(-1, 1, 2)
    to_small = lambda q: (q.reshape(-1, 2) + 0.5) / s.scale - 0.5
    lk = dict(winSize=(s.win, s.win), maxLevel=2,
              criteria=(cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_COUNT, 30, 0.01))
    prev = up(frames[start])
    trail, still = [pos.copy()], 0
    for t in range(start + 1, len(frames)):
        cur = up(frames[t])
        step = np.zeros(2)
        if len(pts) >= s.min_points:
            p1, st1, _ = cv2.calcOpticalFlowPyrLK(prev, cur, to_big(pts), None, **lk)
            p0b, st2, _ = cv2.calcOpticalFlowPyrLK(cur, prev, p1, None, **lk)
            fb = np.linalg.norm(to_small(p0b) - pts, axis=1)
            keep = (st1.ravel() == 1) & (st2.ravel() == 1) & (fb <= s.fb_max)
            if keep.sum() >= s.min_points:
                step = np.median(to_small(p1)[keep] - pts[keep], axis=0)
        pos = pos + step
        pts = seed_points(frames[t], pos, colour, s)   # fresh points: the hand uncovers more of it
        seen = len(pts) >= s.min_points
        trail.append(pos.copy())
        track.alive.append(len(pts))
        still = still + 1 if (seen and np.linalg.norm(step) < s.rest_px) else 0
        if still >= s.rest_frames and track.rest is None:
            track.rest = t - s.rest_frames + 1
        elif still == 0:
            track.rest = None
        prev = cur
    track.points = np.asarray(trail)
    if track.alive[-1] < s.min_points:
        track.lost, track.reason = True, ("lost track: at the end of the video no pixels of the object's "
                                          f"colour ({np.round(colour).astype(int).tolist()}) are near "
                                          "the tracked point")
    elif track.rest is None:
        track.lost, track.reason = True, "lost track: the object never came to rest before the video ends"
    return track
