"""Key frames from the gripper signal: the first close (grasp) and the first open after it (release).

Real datasets record the gripper command beside the video (Bridge's metadata; here the episode's
``gripper`` array, +1 open, -1 closed). The paper takes the moments the gripper closes and reopens
as the two key frames; the official code reads the close frame as the first closed step after an
open one, and the release frame as the first open step after that. A value counts as "closed" below
``threshold`` (0: the middle of [-1, 1]), so a command that ramps between the two still has one edge.

A signal without such a pair is no demonstration of a pick and place: :func:`key_frames` raises
:class:`KeyFrameError` saying which edge is missing, never a guessed frame.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np


class KeyFrameError(ValueError):
    """The gripper signal has no grasp (close after open) or no release after it."""


@dataclass(frozen=True)
class KeyFrames:
    close: int   # the first closed step that follows an open step
    open: int    # the first open step after ``close``


def gripper_closed(gripper, threshold: float = 0.0) -> np.ndarray:
    """Boolean (L,): where the command says "closed" (below ``threshold``; +1 open, -1 closed)."""
    g = np.asarray(gripper, dtype=float)
    if g.ndim != 1:
        raise KeyFrameError(f"the gripper signal must be one value per frame, shape (L,); got shape "
                            f"{g.shape} (pass episode.gripper, not episode.actions)")
    if len(g) == 0:
        raise KeyFrameError("the gripper signal is empty: the episode has no frames")
    if not np.all(np.isfinite(g)):
        bad = int(np.flatnonzero(~np.isfinite(g))[0])
        raise KeyFrameError(f"the gripper signal is not finite at step {bad}: fix the recording")
    return g < threshold


def key_frames(gripper, threshold: float = 0.0) -> KeyFrames:
    """The grasp and release frames of a gripper signal (KeyFrameError with the reason if none)."""
    closed = gripper_closed(gripper, threshold)
    opened = ~closed
    if not opened.any():
        raise KeyFrameError("no grasp event: the gripper is closed in every frame, it never opens "
                            "before closing")
    first_open = int(np.argmax(opened))
    after = np.flatnonzero(closed[first_open:])
    if len(after) == 0:
        raise KeyFrameError("no grasp event: the gripper never closes after being open")
    close = first_open + int(after[0])
    reopen = np.flatnonzero(opened[close:])
    if len(reopen) == 0:
        raise KeyFrameError(f"no release: the gripper closes at frame {close} and never opens again")
    return KeyFrames(close=close, open=close + int(reopen[0]))
