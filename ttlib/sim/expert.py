"""The scripted expert that demonstrates every task: a fixed sequence of waypoints, closed loop.

approach above the block -> descend -> close -> lift -> move above the goal -> descend -> open ->
retreat (straight up, then back to the start pose, so the last frames show the result unhidden). Each phase aims the end effector at a waypoint and emits the 7D action (see
``ttlib.sim.robot``) that moves towards it at a bounded speed, re-reading the scene every step, so a
nudged block or a small tracking error is corrected rather than accumulated:

* the grasp waypoint follows the picked block's current position; for a cube the gripper turns to
  the cube's yaw (modulo 90 degrees, the turn closest to the start), so the fingers close on two
  faces; a cylinder is grasped at the start yaw;
* the place waypoint puts the *block* (not the hand) over the goal: it adds the block's offset in
  the hand, measured while carrying; for stacking it follows the reference block's current top;
* the block is released about 8 mm above its resting height, so it settles without being pushed.

At the default speeds an episode takes about 75 to 100 control steps (10 Hz), like the paper's.
The expert reports failure (``failed`` set, with a reason) when a phase does not converge (IK cannot
reach, or the arm is blocked), when the fingers close on nothing, or when the block drops; the
recorder never keeps such an episode as a demonstration.
"""
from __future__ import annotations

import numpy as np

from ttlib.sim.robot import GRIPPER_CLOSED, GRIPPER_OPEN, MAX_ROTATION, MAX_TRANSLATION
from ttlib.sim.scene import BLOCK_SIZE, Scene
from ttlib.sim.tasks import Task, goal_position
from ttlib.sim.transforms import (euler_to_quat, quat_conjugate, quat_multiply, quat_to_euler,
                                  quat_to_matrix, wrap_angle, yaw_of)

HOVER_Z = 0.11          # end-effector height above the table before descending onto the block
CARRY_Z = 0.13          # height while carrying (the block's bottom clears the other blocks)
RETREAT_Z = 0.12        # straight up to here after releasing, then back home
HOME_POS = (0.38, 0.0, 0.14)   # the start pose's end-effector position (robot.HOME_JOINTS)
GRASP_DZ = 0.004        # end effector this far above the block's centre when the fingers close
RELEASE_DZ = 0.008      # the block's centre this far above its goal height when the fingers open
FAST = 0.014            # metres per step in free space
SLOW = 0.007            # metres per step near contact
HOMEWARD = 0.02         # metres per step on the way back home, hand empty
SLOW_ZONE = 0.03        # switch to SLOW within this distance of a contact waypoint
TURN = 0.15             # radians per step
CLOSE_STEPS = 6
OPEN_STEPS = 4
PHASE_TIMEOUT = 60      # steps: a phase that has not converged by then has failed
MAX_STEPS = 160

PHASES = ("approach", "descend", "close", "lift", "carry", "lower", "release", "retreat", "home",
          "done")


def grasp_yaw(block_quat, shape: str, reference_yaw: float = 0.0) -> float:
    """The end-effector yaw for grasping: a cube's yaw modulo 90 degrees nearest to the reference."""
    if shape != "cube":
        return reference_yaw
    yaw = yaw_of(block_quat)
    k = np.round((reference_yaw - yaw) / (np.pi / 2))
    return float(wrap_angle(yaw + k * np.pi / 2))


def action_towards(ee_pose, target_pos, target_yaw: float, gripper: float, speed: float) -> np.ndarray:
    """The 7D action (end-effector frame) that moves at most ``speed`` towards a pointing-down pose."""
    pos, quat = np.asarray(ee_pose[:3], float), np.asarray(ee_pose[3:7], float)
    err = np.asarray(target_pos, float) - pos
    n = np.linalg.norm(err)
    if n > speed:
        err *= speed / n
    d_pos = quat_to_matrix(quat).T @ err
    target_quat = euler_to_quat((np.pi, 0.0, target_yaw))
    d_rot = quat_to_euler(quat_multiply(quat_conjugate(quat), target_quat))
    d_rot = np.clip(d_rot, -TURN, TURN)
    a = np.r_[np.clip(d_pos, -MAX_TRANSLATION, MAX_TRANSLATION),
              np.clip(d_rot, -MAX_ROTATION, MAX_ROTATION), gripper]
    return a.astype(np.float32)


class ScriptedExpert:
    """Call :meth:`act` with each observation (``ee_pose``, ``finger_width``, ``block_poses``)."""

    def __init__(self, scene: Scene, task: Task, camera=None):
        self.scene, self.task = scene, task
        self.goal = goal_position(scene, task, camera)
        self.shape = scene.blocks[task.pick].shape
        self.phase, self.phase_steps, self.steps = "approach", 0, 0
        self.failed: str | None = None
        self.yaw = 0.0
        self.hand_offset = np.zeros(3)       # ee - block, measured while carrying
        self.start_z = float(scene.blocks[task.pick].position[2])
        self.grasp_step: int | None = None
        self.release_step: int | None = None

    @property
    def done(self) -> bool:
        return self.phase == "done" or self.failed is not None

    def _next(self, phase: str) -> None:
        self.phase, self.phase_steps = phase, 0

    def _fail(self, why: str) -> None:
        self.failed = f"{why} (phase {self.phase}, step {self.steps})"

    def place_target(self, blocks) -> np.ndarray:
        """Where the picked block's centre should be released (follows the reference when stacking)."""
        goal = self.goal.copy()
        if self.task.kind == "stack":
            ref = blocks[self.task.place_ref, :3]
            goal = np.r_[ref[:2], ref[2] + BLOCK_SIZE]
        return goal

    def act(self, obs: dict) -> np.ndarray:
        """The next action; also advances the phase (check :attr:`done` / :attr:`failed` after)."""
        ee = np.asarray(obs["ee_pose"], float)
        blocks = np.asarray(obs["block_poses"], float)
        block = blocks[self.task.pick]
        pos = ee[:3]
        yaw_now = yaw_of(ee[3:7])
        a = None
        for _ in range(len(PHASES)):   # a phase may finish at once and hand over to the next
            ph = self.phase
            if ph == "approach":
                self.yaw = grasp_yaw(block[3:], self.shape, 0.0)
                tgt = np.r_[block[:2], HOVER_Z]
                yaw_err = abs(wrap_angle(self.yaw - yaw_now))
                if np.linalg.norm(tgt - pos) < 0.006 and yaw_err < 0.03:
                    self._next("descend")
                    continue
                a = action_towards(ee, tgt, self.yaw, GRIPPER_OPEN, FAST)
            elif ph == "descend":
                tgt = np.r_[block[:2], block[2] + GRASP_DZ]
                dist = np.linalg.norm(tgt - pos)
                if dist < 0.004:
                    self._next("close")
                    continue
                a = action_towards(ee, tgt, self.yaw, GRIPPER_OPEN, SLOW if dist < SLOW_ZONE else FAST)
            elif ph == "close":
                if self.grasp_step is None:
                    self.grasp_step = self.steps
                if self.phase_steps >= CLOSE_STEPS:
                    if obs["finger_width"] < 0.6 * BLOCK_SIZE:
                        self._fail("the fingers closed on nothing")
                        return action_towards(ee, pos, self.yaw, GRIPPER_CLOSED, 0.0)
                    self._next("lift")
                    continue
                a = action_towards(ee, pos, self.yaw, GRIPPER_CLOSED, 0.0)
            elif ph == "lift":
                tgt = np.r_[pos[:2], CARRY_Z] if self.phase_steps == 0 else self._lift_target
                self._lift_target = tgt
                if abs(tgt[2] - pos[2]) < 0.01:
                    if block[2] - self.start_z < BLOCK_SIZE:
                        self._fail("the block was not lifted")
                        return action_towards(ee, pos, self.yaw, GRIPPER_CLOSED, 0.0)
                    self.hand_offset = pos - block[:3]
                    self._next("carry")
                    continue
                a = action_towards(ee, tgt, self.yaw, GRIPPER_CLOSED, FAST)
            elif ph == "carry":
                if block[2] - self.start_z < BLOCK_SIZE:
                    self._fail("the block dropped")
                    return action_towards(ee, pos, self.yaw, GRIPPER_CLOSED, 0.0)
                self.hand_offset = pos - block[:3]
                goal = self.place_target(blocks)
                tgt = np.r_[goal[:2] + self.hand_offset[:2], CARRY_Z]
                if np.linalg.norm(tgt[:2] - pos[:2]) < 0.004:
                    self._next("lower")
                    continue
                a = action_towards(ee, tgt, self.yaw, GRIPPER_CLOSED, FAST)
            elif ph == "lower":
                goal = self.place_target(blocks)
                tgt = np.r_[goal[:2] + self.hand_offset[:2], goal[2] + RELEASE_DZ + self.hand_offset[2]]
                dist = np.linalg.norm(tgt - pos)
                if dist < 0.004:
                    self._next("release")
                    continue
                a = action_towards(ee, tgt, self.yaw, GRIPPER_CLOSED, SLOW if dist < SLOW_ZONE else FAST)
            elif ph == "release":
                if self.release_step is None:
                    self.release_step = self.steps
                if self.phase_steps >= OPEN_STEPS:
                    self._next("retreat")
                    continue
                a = action_towards(ee, pos, self.yaw, GRIPPER_OPEN, 0.0)
            elif ph == "retreat":
                tgt = np.r_[pos[:2], RETREAT_Z] if self.phase_steps == 0 else self._retreat_target
                self._retreat_target = tgt
                if tgt[2] - pos[2] < 0.01:
                    self._next("home")
                    continue
                a = action_towards(ee, tgt, self.yaw, GRIPPER_OPEN, FAST)
            elif ph == "home":
                tgt = np.asarray(HOME_POS)
                if np.linalg.norm(tgt - pos) < 0.01 and abs(wrap_angle(yaw_now)) < 0.05:
                    self._next("done")
                    continue
                a = action_towards(ee, tgt, 0.0, GRIPPER_OPEN, HOMEWARD)
            else:  # done
                return action_towards(ee, pos, self.yaw, GRIPPER_OPEN, 0.0)
            break
        self.phase_steps += 1
        self.steps += 1
        if self.phase_steps > PHASE_TIMEOUT:
            self._fail("the phase did not converge (IK out of reach or the arm is blocked)")
        elif self.steps > MAX_STEPS:
            self._fail("the episode ran too long")
        return a
