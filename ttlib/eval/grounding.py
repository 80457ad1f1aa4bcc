"""Does a video plan move the block its prompt names?

The alignment judge asks whether one plan did one task. This asks a narrower question of a V+L
model: from the same first frame and the same noise, with one prompt per block ("put the <block i>
in front of the <block i+1>"), does the block that moves change with the prompt? Only the prompt
differs between the plans, so any change in which block moves is the prompt's doing.

For each plan the judge's colour masks give every block's share still at its start in the last
frame (1: untouched, 0: gone). Stacked, they make the *kept matrix* ``K[i, b]``: block b's share
when the prompt names block i. Two summaries of it:

* **hit rate**: how often the block that kept least is the named one, ``argmin_b K[i, b] == i``
  (chance: 1 / number of blocks);
* **contrast**: block b's share when named minus its mean share when another block is named,
  averaged over b. Below 0: naming a block makes it move. It removes each block's own prior (a
  block near the arm may move whatever the prompt says), which the hit rate does not.
"""
from __future__ import annotations

import numpy as np

from .alignment import intent_from_task, judge


def grounding_prompts(scene, camera) -> list:
    """One (task, prompt) per block i: pick block i, put it in front of block i + 1 (mod n)."""
    from ttlib.sim.tasks import Task, regular_prompt

    n = len(scene.blocks)
    tasks = [Task("in_front_of", i, (i + 1) % n) for i in range(n)]
    return [(t, regular_prompt(scene, t, camera)) for t in tasks]


def kept_shares(frames, scene, task, camera) -> np.ndarray:
    """Every block's share still at its start in the plan's last frame, in block order."""
    j = judge(frames, intent_from_task(scene, task, camera))
    kept = {task.pick: j.pick_left, **j.others_kept}
    return np.array([kept[b] for b in range(len(scene.blocks))], dtype=float)


def grounding_summary(kept) -> dict:
    """``kept``: (n, n) matrix, row i = the blocks' shares kept when the prompt names block i.
    Returns ``{"hit_rate", "contrast", "chance", "moved_most"}`` (moved_most: per row, the block
    that kept least)."""
    k = np.asarray(kept, dtype=float)
    if k.ndim != 2 or k.shape[0] != k.shape[1] or k.shape[0] < 2:
        raise ValueError(f"kept must be a square (n, n) matrix with n >= 2 (row i: prompt names "
                         f"block i), got shape {k.shape}")
    n = k.shape[0]
    moved = k.argmin(axis=1)
    off = (k.sum(axis=0) - np.diag(k)) / (n - 1)          # column b's mean over the other rows
    return {"hit_rate": float(np.mean(moved == np.arange(n))),
            "contrast": float(np.mean(np.diag(k) - off)),
            "chance": 1.0 / n, "moved_most": moved.tolist()}
