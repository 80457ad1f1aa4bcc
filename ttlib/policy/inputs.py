"""Checking and preparing the policy's inputs, so a wrong shape fails early and says what it wanted."""
from __future__ import annotations

import torch


def check_shape(name: str, x: torch.Tensor, expected: tuple, hint: str = "") -> None:
    """Raise ValueError unless x.shape matches `expected` (None = any size, e.g. the batch)."""
    shape = tuple(x.shape)
    ok = len(shape) == len(expected) and all(e is None or e == s for e, s in zip(expected, shape))
    if not ok:
        want = "(" + ", ".join("B" if e is None else str(e) for e in expected) + ")"
        extra = ""
        if len(shape) == len(expected) and len(shape) >= 3 and shape[-1] == 3 and expected[-3] == 3:
            extra = " It looks channels-last (..., H, W, 3): permute it to (..., 3, H, W)."
        raise ValueError(f"{name} must have shape {want}, got {shape}.{extra}{hint}")


def to_float_image(x: torch.Tensor) -> torch.Tensor:
    """uint8 in [0, 255] or float in [0, 1] -> float centred on 0 (roughly [-1, 1])."""
    if x.dtype == torch.uint8:
        x = x.float() / 255.0
    elif not torch.is_floating_point(x):
        raise ValueError(f"images must be uint8 or float in [0, 1], got dtype {x.dtype}")
    return x.float() * 2.0 - 1.0


def robot_state(ee_pose, finger_width, gripper_state: bool, motion=None) -> torch.Tensor:
    """What the pose token reads: the pose (..., 7), with ``gripper_state`` the fingers' opening
    (..., ) appended as one more number (..., 8), then ``motion`` (..., 3) if given (the move since
    the previous query: :func:`chunk_motion` in training, :class:`MotionMemory` in closed loop).
    The same function builds it for training samples and for closed-loop observations, so the two
    can never disagree."""
    pose = torch.as_tensor(ee_pose, dtype=torch.float32)
    if motion is not None:
        motion = torch.as_tensor(motion, dtype=torch.float32)
        if motion.shape != pose.shape[:-1] + (3,):
            raise ValueError(f"motion must have shape {tuple(pose.shape[:-1]) + (3,)} (an xyz move "
                             f"per pose), got {tuple(motion.shape)}")
        return torch.cat([robot_state(pose, finger_width, gripper_state), motion], dim=-1)
    if not gripper_state:
        return pose
    if finger_width is None:
        raise ValueError("this policy reads the fingers' opening (gripper_state): give finger_width")
    width = torch.as_tensor(finger_width, dtype=torch.float32)
    if width.shape != pose.shape[:-1]:
        raise ValueError(f"finger_width must have shape {tuple(pose.shape[:-1])} (one per pose), "
                         f"got {tuple(width.shape)}")
    return torch.cat([pose, width[..., None]], dim=-1)


def chunk_motion(ee_pose, every: int) -> torch.Tensor:
    """(L, 7) poses of one episode -> (L, 3): xyz at t minus xyz at max(t - every, 0).

    In closed loop the policy is queried every ``every`` (= chunk) steps, so this is the move it
    sees there: since its previous query, zero at the first.
    """
    xyz = torch.as_tensor(ee_pose, dtype=torch.float32)[:, :3]
    if every < 1:
        raise ValueError(f"every must be >= 1, got {every}")
    before = torch.arange(len(xyz)).sub(every).clamp(min=0)
    return xyz - xyz[before]


class MotionMemory:
    """The closed-loop side of :func:`chunk_motion`: remembers the xyz of the previous query."""

    def __init__(self):
        self.previous = None

    def __call__(self, ee_pose) -> torch.Tensor:
        xyz = torch.as_tensor(ee_pose, dtype=torch.float32)[..., :3]
        move = torch.zeros_like(xyz) if self.previous is None else xyz - self.previous
        self.previous = xyz.clone()
        return move
