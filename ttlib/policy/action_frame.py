"""Which frame a policy's translations are in: the hand's own, or the hand's *start* frame.

The world's action (``ttlib.sim.robot``) moves the end effector in its own frame, which turns with
the hand. The expert turns the gripper to a cube's yaw before it grasps, so from then on its
recorded (dx, dy) are rotated by that yaw: the same move over the table has other numbers in a
cube's demonstration than in a cylinder's. A policy that cannot read the yaw from the image must
then average labels that disagree (measured: every failure of the phase-5 DiVA on 200 validation
scenes picked a cube, and its failures rose with the cube's yaw).

With ``action_frame = "start"`` the policy learns and predicts translations in the frame of the
hand's start pose (pointing down, yaw 0; for a hand at yaw 0 the two frames are one), which stays
put while the hand turns; each executed step is turned back into the hand's frame with the pose at
that step, as the world expects. The rotation and gripper numbers are unchanged.
"""
from __future__ import annotations

import numpy as np

FRAMES = ("hand", "start")
START_QUAT = (1.0, 0.0, 0.0, 0.0)   # xyzw of the start pose: pointing down, yaw 0 (robot.HOME_JOINTS)


def _matrices(quats: np.ndarray) -> np.ndarray:
    """(..., 4) unit quaternions xyzw -> (..., 3, 3) rotation matrices."""
    q = np.asarray(quats, np.float64)
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    x, y, z, w = np.moveaxis(q, -1, 0)
    return np.stack([
        np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)], -1),
        np.stack([2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)], -1),
        np.stack([2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)], -1)], -2)


def check_frame(frame: str) -> str:
    if frame not in FRAMES:
        raise ValueError(f"action_frame must be one of {FRAMES}, got {frame!r}")
    return frame


def hand_to_start(actions, quats) -> np.ndarray:
    """Actions (..., 7) with translations in the hand's frame at poses ``quats`` (..., 4) -> the same
    actions with translations in the start frame."""
    a = np.array(actions, np.float32, copy=True)
    start_t = _matrices(np.asarray(START_QUAT)).T
    rot = start_t @ _matrices(quats)                         # hand frame -> start frame
    a[..., :3] = np.einsum("...ij,...j->...i", rot, a[..., :3].astype(np.float64))
    return a


def start_to_hand(action, quat) -> np.ndarray:
    """One action (7,) with its translation in the start frame -> in the hand's frame at ``quat``."""
    a = np.array(action, np.float32, copy=True)
    rot = _matrices(np.asarray(quat)).T @ _matrices(np.asarray(START_QUAT))   # start -> hand
    a[:3] = rot @ a[:3].astype(np.float64)
    return a
