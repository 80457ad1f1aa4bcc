"""Quaternions and rotations in plain NumPy (x, y, z, w order, as pybullet uses).

The action interface, the expert and the camera all turn rotations into one another; doing it in
NumPy (not through a pybullet client) keeps those pieces pure functions that a test, or a learner,
can call without a simulator.
"""
from __future__ import annotations

import numpy as np


def quat_multiply(a, b) -> np.ndarray:
    """The Hamilton product a * b (apply b first, then a), both xyzw."""
    ax, ay, az, aw = np.asarray(a, dtype=float)
    bx, by, bz, bw = np.asarray(b, dtype=float)
    return np.array([
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
        aw * bw - ax * bx - ay * by - az * bz,
    ])


def quat_conjugate(q) -> np.ndarray:
    """The inverse of a unit quaternion."""
    x, y, z, w = np.asarray(q, dtype=float)
    return np.array([-x, -y, -z, w])


def quat_normalize(q) -> np.ndarray:
    q = np.asarray(q, dtype=float)
    return q / np.linalg.norm(q)


def quat_to_matrix(q) -> np.ndarray:
    """3 x 3 rotation matrix of a unit quaternion (xyzw)."""
    x, y, z, w = quat_normalize(q)
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ])


def euler_to_quat(rpy) -> np.ndarray:
    """Roll (x), pitch (y), yaw (z) in radians to a quaternion, R = Rz(yaw) Ry(pitch) Rx(roll).

    The same convention as ``pybullet.getQuaternionFromEuler``.
    """
    r, p, y = (0.5 * float(v) for v in rpy)
    cr, sr, cp, sp, cy, sy = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
    return np.array([
        sr * cp * cy - cr * sp * sy,
        cr * sp * cy + sr * cp * sy,
        cr * cp * sy - sr * sp * cy,
        cr * cp * cy + sr * sp * sy,
    ])


def quat_to_euler(q) -> np.ndarray:
    """The inverse of :func:`euler_to_quat` (pitch kept in [-pi/2, pi/2])."""
    x, y, z, w = quat_normalize(q)
    roll = np.arctan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    pitch = np.arcsin(np.clip(2 * (w * y - z * x), -1.0, 1.0))
    yaw = np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    return np.array([roll, pitch, yaw])


def yaw_of(q) -> float:
    """The heading (rotation about world z) of a quaternion."""
    return float(quat_to_euler(q)[2])


def wrap_angle(a):
    """An angle wrapped into [-pi, pi)."""
    return (np.asarray(a) + np.pi) % (2 * np.pi) - np.pi


def quarter_turn_error(a, b):
    """How far apart two grasp yaws are for a cube, in degrees in [0, 45]: a cube looks the same
    after a quarter turn, so 0 and 90 degrees are the same grasp and 44 and -44 nearly so."""
    return np.degrees(np.abs(wrap_angle(4 * (np.asarray(a, float) - np.asarray(b, float)))) / 4)
