"""The paper's success rules, as pure functions of object trajectories (NumPy arrays).

From the paper's appendix ("Simulation Experiment Details"), with a block diameter D = 5 cm:

* **pick**: the picked block's vertical displacement above its start height exceeds one diameter
  (strictly: z_t - z_0 > D) for **more than 5** timesteps (counted over the whole trajectory, not
  necessarily in a row): exactly 5 such steps is not a pick, 6 is;
* **place, near tasks**: at some timestep the planar (xy) distance from the picked block to its goal
  is <= 3 D and the vertical distance is <= D / 2;
* **place, stack task**: at some timestep planar <= D and vertical <= D / 2;
* **overall success**: pick and place.

A trajectory is an array (T, 3) of the picked block's centre (extra columns, e.g. a quaternion,
are ignored), or the (T, N, 7) block poses of an episode with the block's index.
"""
from __future__ import annotations

import numpy as np

BLOCK_DIAMETER = 0.05
PICK_MIN_STEPS = 5              # the lift must last MORE than this many timesteps
NEAR_PLANAR = 3 * BLOCK_DIAMETER
STACK_PLANAR = 1 * BLOCK_DIAMETER
VERTICAL_TOL = BLOCK_DIAMETER / 2


def _xyz(traj) -> np.ndarray:
    t = np.asarray(traj, dtype=float)
    if t.ndim != 2 or t.shape[1] < 3:
        raise ValueError(f"a trajectory is (T, 3) positions (or (T, 7) poses), got shape {t.shape}")
    return t[:, :3]


def lifted_steps(traj, diameter: float = BLOCK_DIAMETER) -> int:
    """How many timesteps the block is more than one diameter above its start height."""
    xyz = _xyz(traj)
    return int(np.sum(xyz[:, 2] - xyz[0, 2] > diameter))


def pick_success(traj, diameter: float = BLOCK_DIAMETER, min_steps: int = PICK_MIN_STEPS) -> bool:
    """Lifted above one diameter for more than ``min_steps`` timesteps."""
    return lifted_steps(traj, diameter) > min_steps


def goal_distances(traj, goal) -> tuple[np.ndarray, np.ndarray]:
    """Per-timestep planar (xy) and vertical (|z|) distances from the block to the goal."""
    xyz = _xyz(traj)
    goal = np.asarray(goal, dtype=float).reshape(3)
    planar = np.linalg.norm(xyz[:, :2] - goal[:2], axis=1)
    vertical = np.abs(xyz[:, 2] - goal[2])
    return planar, vertical


def place_success(traj, goal, kind: str, diameter: float = BLOCK_DIAMETER) -> bool:
    """At some timestep within the planar tolerance (3 D near, 1 D stack) and D / 2 vertically."""
    if kind not in ("near", "stack"):
        raise ValueError(f"kind is 'near' or 'stack', got {kind!r}")
    planar, vertical = goal_distances(traj, goal)
    tol = (3 if kind == "near" else 1) * diameter
    return bool(np.any((planar <= tol) & (vertical <= diameter / 2)))


def success(traj, goal, kind: str, diameter: float = BLOCK_DIAMETER) -> dict:
    """``{"pick": bool, "place": bool, "success": pick and place}``."""
    pick = pick_success(traj, diameter)
    place = place_success(traj, goal, kind, diameter)
    return {"pick": pick, "place": place, "success": bool(pick and place)}


def episode_success(block_poses, pick: int, goal, kind: str) -> dict:
    """:func:`success` of block ``pick`` in (T, N, 7) block poses."""
    return success(np.asarray(block_poses)[:, pick, :3], goal, kind)
