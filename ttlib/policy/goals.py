"""Which frames of a demonstration (or of an imagined video) DiVA gets as its N goal frames.

At test time the goals are the video model's frames; in training they come from the recorded
demonstration. Demonstrations differ in length while the video model always makes the same number
of frames, so the paper adds *temporal noise*: cut the demonstration into N equal groups and take
one random frame from each, rather than always the same evenly spaced ones. The policy then learns
not to rely on a goal frame sitting at an exact time.
"""
from __future__ import annotations

import torch


def _check(length: int, n: int) -> None:
    if n < 1:
        raise ValueError(f"need at least one goal frame, got n={n}")
    if length < 1:
        raise ValueError(f"the demonstration has no frames (length={length})")


def group_bounds(length: int, n: int) -> torch.Tensor:
    """Edges of N equal groups over frames 0..length-1: group i is [bounds[i], bounds[i+1])."""
    _check(length, n)
    return torch.div(torch.arange(n + 1) * length, n, rounding_mode="floor")


def even_goal_indices(length: int, n: int) -> torch.Tensor:
    """N frame indices evenly spaced from the first frame to the last (repeats if length < n)."""
    _check(length, n)
    if n == 1:
        return torch.tensor([length - 1])  # one goal: the final frame, where the task is done
    return torch.round(torch.linspace(0, length - 1, n)).long()


def temporal_noise_goal_indices(length: int, n: int, generator: torch.Generator | None = None) -> torch.Tensor:
    """One frame drawn uniformly from each of N equal groups of the demonstration (sorted).

    When length < n some groups are empty; those take the nearest earlier frame, so the result
    still has n sorted entries.
    """
    lo = group_bounds(length, n)
    start, stop = lo[:-1], torch.maximum(lo[1:], lo[:-1] + 1)   # an empty group keeps one frame
    u = torch.rand(n, generator=generator)
    idx = start + (u * (stop - start)).long()
    return idx.clamp(max=length - 1)
