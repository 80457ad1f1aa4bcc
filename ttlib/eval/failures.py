"""Why a rollout failed, in one word: the first thing to look at when a policy's success rate is low.

A success rate says how often; the failure mode says what to fix. From one episode's record
(:func:`ttlib.eval.rollout.rollout_episode`), a failed episode is, in this order:

* ``wrong block``: another block was lifted more than one diameter (the plan or prompt was misread);
* ``no reach``:    the gripper never came within ``REACH`` (planar) of the block it should pick;
* ``no grasp``:    it came that close, but the block was not lifted long enough for the pick rule;
* ``misplaced``:   picked, but never within the place tolerance of the goal;
* ``policy error``: the episode ended on a non-finite action or a runner failure.

Many ``no reach`` failures point at where the policy goes (the plan's reading); many ``no grasp``
at the last centimetres and the gripper's timing; ``misplaced`` at the carry.
"""
from __future__ import annotations

from collections import Counter

REACH = 0.02          # m, planar: the gripper was over the block
MODES = ("success", "wrong block", "no reach", "no grasp", "misplaced", "policy error")


def failure_mode(result: dict) -> str:
    """One episode's outcome as one of :data:`MODES`.

    Needs ``success``, ``pick``, ``reason``, ``closest_approach_m`` (the smallest planar distance
    from the end effector to the picked block) and ``other_lift_m`` (the largest lift of any other
    block), all of which ``rollout_episode`` records.
    """
    from ttlib.sim.metrics import BLOCK_DIAMETER

    missing = [k for k in ("success", "pick", "reason", "closest_approach_m", "other_lift_m") if k not in result]
    if missing:
        raise KeyError(f"an episode record needs {missing} to be classified (from rollout_episode)")
    if result["success"]:
        return "success"
    if str(result["reason"]).startswith(("policy failed", "no gesture")):
        return "policy error"
    if result["other_lift_m"] > BLOCK_DIAMETER:
        return "wrong block"
    if not result["pick"]:
        return "no reach" if result["closest_approach_m"] > REACH else "no grasp"
    return "misplaced"


def failure_counts(results: list[dict]) -> dict:
    """``{mode: episodes}`` over a list of episode records, every mode present (zero if none)."""
    c = Counter(failure_mode(r) for r in results)
    return {m: int(c.get(m, 0)) for m in MODES}
