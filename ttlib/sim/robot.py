"""The Franka Panda and the 7D action interface the paper uses.

Action (7 floats, one per control step at ``control_hz``, 10 Hz by default)::

    (dx, dy, dz, droll, dpitch, dyaw, gripper)

* ``dx, dy, dz``: translation of the end effector, metres, **in the end-effector frame** (its z axis
  points out of the fingers, so with the gripper pointing down +z moves it down towards the table).
* ``droll, dpitch, dyaw``: rotation, radians, also in the end-effector frame, as Euler angles with
  the pybullet convention (R = Rz(dyaw) Ry(dpitch) Rx(droll)); the new orientation is the current one
  times this rotation.
* ``gripper`` in [-1, 1]: **+1 open, -1 closed**; values between set the finger opening linearly
  (each finger at (g + 1) / 2 * 4 cm).

Actions are clipped to :data:`ACTION_LOW` / :data:`ACTION_HIGH` (3 cm and 0.25 rad per step) before
use. The delta is applied to the end effector's measured pose, turned into joint targets by
``calculateInverseKinematics`` on link 11 (the grasp target between the fingertips), and tracked by
position motors over the physics substeps of one control step.

Rendering: the Panda's visual meshes (about 100k triangles) cost ~20 ms a frame in pybullet's
software renderer. The robot is therefore loaded from a copy of ``franka_panda/panda.urdf`` written
at run time whose visual shapes are the arm's own convex collision hulls (~3k triangles, ~2 ms a
frame): same kinematics, same physics, and it still reads as the arm, with a dark gripper that
stands out against the white links.
"""
from __future__ import annotations

import hashlib
import os
import re
import tempfile
from pathlib import Path

import numpy as np

from ttlib.sim.transforms import euler_to_quat, quat_multiply, quat_to_matrix

EE_LINK = 11                     # panda_grasptarget: between the fingertips
ARM_JOINTS = tuple(range(7))
FINGER_JOINTS = (9, 10)
FINGER_MAX = 0.04                # each finger's travel, metres
ARM_FORCES = (87.0,) * 4 + (12.0,) * 3
IK_ITERATIONS = 6                # IK steps on the kinematic twin per control step (at most)
ARM_POSITION_GAIN = 0.2          # pybullet's default (0.1) lags ~3 mm per 2 cm step; 0.4 oscillates
FINGER_FORCE = 40.0
FINGER_FRICTION = 1.5

MAX_TRANSLATION = 0.03           # metres per control step, each axis
MAX_ROTATION = 0.25              # radians per control step, each axis
ACTION_LOW = np.array([-MAX_TRANSLATION] * 3 + [-MAX_ROTATION] * 3 + [-1.0], dtype=np.float32)
ACTION_HIGH = -ACTION_LOW
GRIPPER_OPEN, GRIPPER_CLOSED = 1.0, -1.0

# Joint angles of the start pose: gripper pointing down 14 cm above the table at (0.38, 0), yaw 0
# (end-effector orientation = Euler (pi, 0, 0), quaternion (1, 0, 0, 0)): at the top edge of the
# image, fingers in view, hiding no block in the first frame (where the gesture is clicked).
HOME_JOINTS = (0.0, -0.1179, 0.0, -2.7874, 0.0, 2.6692, 0.785398)
# Where the end effector may be sent (a box over the table, metres); targets are clipped into it.
EE_BOX = ((0.25, 0.80), (-0.35, 0.35), (0.005, 0.40))

# Joint limits of the 9 movable joints (7 arm + 2 fingers) for the null-space IK.
_LOWER = [-2.9671, -1.8326, -2.9671, -3.1416, -2.9671, -0.0873, -2.9671, 0.0, 0.0]
_UPPER = [2.9671, 1.8326, 2.9671, 0.0, 2.9671, 3.8223, 2.9671, 0.04, 0.04]
_RANGES = [u - l for l, u in zip(_LOWER, _UPPER)]

ARM_RGBA = (0.92, 0.92, 0.92, 1.0)
HAND_RGBA = (0.18, 0.18, 0.20, 1.0)
_HAND_LINKS = ("panda_hand", "panda_leftfinger", "panda_rightfinger")


def clip_action(action) -> np.ndarray:
    """The action as float32, clipped to the documented limits (ValueError if not 7 finite numbers)."""
    a = np.asarray(action, dtype=np.float64).reshape(-1)
    if a.shape != (7,) or not np.all(np.isfinite(a)):
        raise ValueError(f"an action is 7 finite numbers (dx, dy, dz, droll, dpitch, dyaw, gripper), "
                         f"got {np.asarray(action).tolist()!r}")
    return np.clip(a, ACTION_LOW, ACTION_HIGH).astype(np.float32)


def lite_panda_urdf() -> Path:
    """Path of the cheap-to-render Panda URDF (written once per machine into the temp folder)."""
    import pybullet_data

    src_dir = Path(pybullet_data.getDataPath()) / "franka_panda"
    text = (src_dir / "panda.urdf").read_text()
    mesh_dir = (src_dir / "meshes" / "collision").as_posix() + "/"
    text = re.sub(r"package://meshes/(visual|collision)/", mesh_dir, text)

    def colour_link(m):  # the visual's material colour: white links, dark gripper
        body = m.group(0)
        name = m.group(1)
        rgba = HAND_RGBA if name in _HAND_LINKS else ARM_RGBA
        body = re.sub(r"<visual>(.*?)</visual>",
                      lambda v: re.sub(r"<material[^>]*/>|<material.*?</material>",
                                       f'<material name="{name}_c"><color rgba="{" ".join(map(str, rgba))}"/>'
                                       f"</material>", v.group(0), flags=re.S),
                      body, flags=re.S)
        return body

    text = re.sub(r'<link name="([a-z0-9_]+)">.*?</link>', colour_link, text, flags=re.S)
    digest = hashlib.sha256(text.encode()).hexdigest()[:12]
    path = Path(tempfile.gettempdir()) / f"ttlib_panda_lite_{digest}.urdf"
    if not path.exists():
        tmp = path.with_suffix(f".{os.getpid()}.tmp")
        tmp.write_text(text)
        os.replace(tmp, path)
    return path


class Panda:
    """One Panda in one pybullet client: reset, read the end-effector pose, apply 7D actions.

    Inverse kinematics runs on a kinematic twin of the arm in a second, private DIRECT client:
    pybullet's ``calculateInverseKinematics`` takes one damped least-squares step from the joint
    angles it finds in the client (its ``maxNumIterations`` does not refine here: a 0.2 rad turn came
    out 2.7 cm off), so it is iterated on the twin, whose joints may be reset freely, until the
    twin's link 11 sits on the target. Resetting the real arm's joints instead would zero its
    velocities and disturb the physics.
    """

    def __init__(self, client: int, base=(0.0, 0.0, 0.0)):
        import pybullet as p

        self.p, self.client = p, client
        urdf = str(lite_panda_urdf())
        self.body = p.loadURDF(urdf, base, useFixedBase=True, physicsClientId=client)
        self.ik_client = p.connect(p.DIRECT)
        self.ik_body = p.loadURDF(urdf, base, useFixedBase=True, physicsClientId=self.ik_client)
        self.ik_error = 0.0
        for j in FINGER_JOINTS:
            p.changeDynamics(self.body, j, lateralFriction=FINGER_FRICTION, spinningFriction=0.05,
                             frictionAnchor=True, physicsClientId=client)
        # The fingers are two independent joints; when both push at full force on a block, any
        # sideways shift of the pair is in balance, and a carried cylinder slides to and fro along
        # the closing axis. A gear constraint (the URDF's mimic, which pybullet ignores) keeps them
        # symmetric, so the grasp stays centred.
        gear = p.createConstraint(self.body, FINGER_JOINTS[0], self.body, FINGER_JOINTS[1],
                                  jointType=p.JOINT_GEAR, jointAxis=[1, 0, 0],
                                  parentFramePosition=[0, 0, 0], childFramePosition=[0, 0, 0],
                                  physicsClientId=client)
        p.changeConstraint(gear, gearRatio=-1, erp=0.1, maxForce=50, physicsClientId=client)
        self.reset()

    def close(self) -> None:
        if self.ik_client is not None:
            try:
                self.p.disconnect(physicsClientId=self.ik_client)
            except Exception:
                pass
            self.ik_client = None

    def reset(self, joints=HOME_JOINTS, gripper: float = GRIPPER_OPEN) -> None:
        p = self.p
        width = self.finger_target(gripper)
        for j, q in zip(ARM_JOINTS, joints):
            p.resetJointState(self.body, j, q, physicsClientId=self.client)
        for j in FINGER_JOINTS:
            p.resetJointState(self.body, j, width, physicsClientId=self.client)
        self._command_joints(list(joints), width)
        self.target_pos, self.target_quat = self.ee_pose()

    @staticmethod
    def finger_target(gripper: float) -> float:
        """Each finger's opening (metres) for a gripper command in [-1, 1] (+1 open)."""
        return float(np.clip((gripper + 1.0) / 2.0, 0.0, 1.0) * FINGER_MAX)

    def ee_pose(self) -> tuple[np.ndarray, np.ndarray]:
        """The end effector's (link 11) world position (3,) and orientation quaternion (4, xyzw)."""
        st = self.p.getLinkState(self.body, EE_LINK, computeForwardKinematics=True,
                                 physicsClientId=self.client)
        return np.array(st[4]), np.array(st[5])

    def finger_width(self) -> float:
        """The measured distance between the fingers (metres, 0 to 0.08)."""
        return float(sum(self.p.getJointState(self.body, j, physicsClientId=self.client)[0]
                         for j in FINGER_JOINTS))

    def joint_positions(self) -> np.ndarray:
        return np.array([self.p.getJointState(self.body, j, physicsClientId=self.client)[0]
                         for j in ARM_JOINTS])

    def target_from_action(self, action) -> tuple[np.ndarray, np.ndarray, float]:
        """Where a (clipped) action sends the end effector: world position, quaternion, gripper."""
        a = clip_action(action)
        pos, quat = self.ee_pose()
        tpos = pos + quat_to_matrix(quat) @ a[:3].astype(float)
        tpos = np.array([np.clip(tpos[i], *EE_BOX[i]) for i in range(3)])
        tquat = quat_multiply(quat, euler_to_quat(a[3:6]))
        return tpos, tquat / np.linalg.norm(tquat), float(a[6])

    def solve_ik(self, pos, quat, iterations: int = IK_ITERATIONS) -> tuple[list, float]:
        """Joint angles (7) that put link 11 at a world pose, and the remaining position error (m).

        The first step uses pybullet's null-space IK (joint limits, pulled towards the home pose, so
        the elbow stays up); it stalls about a millimetre off, where the pull balances the error, so
        the next steps are plain damped least squares from there, which converge to ~0.01 mm.
        """
        p, ik, body = self.p, self.ik_client, self.ik_body
        q = list(self.joint_positions())
        pos, quat = list(map(float, pos)), list(map(float, quat))
        err = float("inf")
        for it in range(iterations + 1):
            for j, qj in zip(ARM_JOINTS, q):
                p.resetJointState(body, j, qj, physicsClientId=ik)
            st = p.getLinkState(body, EE_LINK, computeForwardKinematics=True, physicsClientId=ik)
            err = float(np.linalg.norm(np.subtract(st[4], pos)))
            if it == iterations or (err < 5e-5 and 1.0 - abs(float(np.dot(st[5], quat))) < 1e-7):
                break
            limits = {} if it else {"lowerLimits": _LOWER, "upperLimits": _UPPER,
                                    "jointRanges": _RANGES,
                                    "restPoses": list(HOME_JOINTS) + [0.02, 0.02]}
            q = list(p.calculateInverseKinematics(body, EE_LINK, pos, quat, maxNumIterations=20,
                                                  residualThreshold=1e-5, physicsClientId=ik,
                                                  **limits)[:7])
            q = [float(np.clip(v, lo, hi)) for v, lo, hi in zip(q, _LOWER, _UPPER)]
        return q, err

    def command_pose(self, pos, quat, gripper: float) -> None:
        """Solve IK for a world pose of link 11 and set the joint motors' targets.

        ``ik_error`` keeps how far the best solution stays from the target (metres): millimetres
        or less within reach, more when the pose is out of reach.
        """
        q, self.ik_error = self.solve_ik(pos, quat)
        self.target_pos, self.target_quat = np.asarray(pos, float), np.asarray(quat, float)
        self._command_joints(q, self.finger_target(gripper))

    def _command_joints(self, arm, width) -> None:
        p = self.p
        p.setJointMotorControlArray(self.body, list(ARM_JOINTS), p.POSITION_CONTROL,
                                    targetPositions=arm, forces=list(ARM_FORCES),
                                    positionGains=[ARM_POSITION_GAIN] * len(ARM_JOINTS),
                                    physicsClientId=self.client)
        p.setJointMotorControlArray(self.body, list(FINGER_JOINTS), p.POSITION_CONTROL,
                                    targetPositions=[width, width], forces=[FINGER_FORCE] * 2,
                                    physicsClientId=self.client)
