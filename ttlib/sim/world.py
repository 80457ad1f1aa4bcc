"""The tabletop world: a private pybullet client holding the table, the Panda and four blocks.

Always ``p.connect(p.DIRECT)`` (no GUI, so it runs headless and in worker processes), and every call
names this world's own client id, so several worlds can live in one process. ``reset(scene)``
rebuilds everything from scratch (``resetSimulation``), so an episode never depends on the one
before it: the same scene and actions give the same bytes in any process, in any order.
"""
from __future__ import annotations

import time

import numpy as np

from ttlib.sim.camera import Camera
from ttlib.sim.robot import Panda, clip_action
from ttlib.sim.scene import BLOCK_RADIUS, COLOURS, Scene

TABLE_RGBA = (0.76, 0.64, 0.48, 1.0)
TABLE_HALF_EXTENTS = (0.55, 0.60, 0.02)
TABLE_CENTRE = (0.40, 0.0, -0.02)      # top face at z = 0
BLOCK_MASS = 0.08                       # kg
BLOCK_FRICTION = 1.0
TABLE_FRICTION = 0.6


class World:
    """One simulator. ``reset(scene)``, then ``step(action)`` at the control rate; ``render()`` films.

    ``control_hz`` is the action rate (10 Hz: one action per 0.1 s); each action is held for
    ``physics_hz / control_hz`` physics substeps (24 at 240 Hz).
    """

    def __init__(self, camera: Camera | None = None, image_hw=None, control_hz: int = 10,
                 physics_hz: int = 240):
        import pybullet as p

        if physics_hz % control_hz:
            raise ValueError(f"physics_hz ({physics_hz}) must be a multiple of control_hz ({control_hz})")
        self.p = p
        self.camera = camera or Camera(tuple(image_hw) if image_hw is not None else (64, 96))
        self.control_hz, self.physics_hz = int(control_hz), int(physics_hz)
        self.substeps = self.physics_hz // self.control_hz
        self.client = p.connect(p.DIRECT)
        self.scene: Scene | None = None
        self.robot: Panda | None = None
        self.block_ids: list[int] = []
        self.render_seconds, self.frames_rendered = 0.0, 0

    # -- lifecycle ------------------------------------------------------------------------------
    def reset(self, scene: Scene) -> None:
        """Rebuild the world from nothing with this scene's blocks; the arm at its home pose."""
        p, c = self.p, self.client
        if self.robot is not None:
            self.robot.close()
        p.resetSimulation(physicsClientId=c)
        p.setPhysicsEngineParameter(fixedTimeStep=1.0 / self.physics_hz, numSolverIterations=60,
                                    deterministicOverlappingPairs=1, physicsClientId=c)
        p.setGravity(0, 0, -9.81, physicsClientId=c)
        col = p.createCollisionShape(p.GEOM_BOX, halfExtents=TABLE_HALF_EXTENTS, physicsClientId=c)
        vis = p.createVisualShape(p.GEOM_BOX, halfExtents=TABLE_HALF_EXTENTS, rgbaColor=TABLE_RGBA,
                                  physicsClientId=c)
        self.table_id = p.createMultiBody(0, col, vis, TABLE_CENTRE, physicsClientId=c)
        p.changeDynamics(self.table_id, -1, lateralFriction=TABLE_FRICTION, physicsClientId=c)
        self.robot = Panda(c)
        self.block_ids = [self._make_block(b) for b in scene.blocks]
        self.scene = scene
        for _ in range(self.substeps):   # let contacts settle with the arm held at home
            p.stepSimulation(physicsClientId=c)

    def _make_block(self, block) -> int:
        p, c = self.p, self.client
        rgba = COLOURS[block.colour]
        if block.shape == "cube":
            he = [BLOCK_RADIUS] * 3
            col = p.createCollisionShape(p.GEOM_BOX, halfExtents=he, physicsClientId=c)
            vis = p.createVisualShape(p.GEOM_BOX, halfExtents=he, rgbaColor=rgba, physicsClientId=c)
        else:
            h = 2 * BLOCK_RADIUS
            col = p.createCollisionShape(p.GEOM_CYLINDER, radius=BLOCK_RADIUS, height=h,
                                         physicsClientId=c)
            vis = p.createVisualShape(p.GEOM_CYLINDER, radius=BLOCK_RADIUS, length=h, rgbaColor=rgba,
                                      physicsClientId=c)
        body = p.createMultiBody(BLOCK_MASS, col, vis, block.position, block.orientation,
                                 physicsClientId=c)
        p.changeDynamics(body, -1, lateralFriction=BLOCK_FRICTION, spinningFriction=0.002,
                         rollingFriction=0.0005, physicsClientId=c)
        return body

    def close(self) -> None:
        if self.robot is not None:
            self.robot.close()
        if self.client is not None:
            try:
                self.p.disconnect(physicsClientId=self.client)
            except Exception:  # already gone
                pass
            self.client = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def __del__(self):
        try:
            self.close()
        except Exception:
            pass

    # -- acting ---------------------------------------------------------------------------------
    def step(self, action) -> float:
        """Apply one 7D action (clipped) for one control step; returns the pose-tracking error (m).

        The error is the distance from the end effector to where the action sent it, after the
        step: a few millimetres normally, centimetres when IK cannot reach or the arm is blocked.
        """
        tpos, tquat, grip = self.robot.target_from_action(clip_action(action))
        self.robot.command_pose(tpos, tquat, grip)
        for _ in range(self.substeps):
            self.p.stepSimulation(physicsClientId=self.client)
        pos, _ = self.robot.ee_pose()
        return float(np.linalg.norm(pos - tpos))

    # -- observing ------------------------------------------------------------------------------
    def block_poses(self) -> np.ndarray:
        """(4, 7) block poses: centre xyz and quaternion xyzw, in the scene's block order."""
        out = np.empty((len(self.block_ids), 7))
        for i, b in enumerate(self.block_ids):
            pos, quat = self.p.getBasePositionAndOrientation(b, physicsClientId=self.client)
            out[i, :3], out[i, 3:] = pos, quat
        return out

    def ee_pose(self) -> np.ndarray:
        """(7,) end-effector pose: xyz and quaternion xyzw."""
        pos, quat = self.robot.ee_pose()
        return np.r_[pos, quat]

    def finger_width(self) -> float:
        return self.robot.finger_width()

    def render(self) -> np.ndarray:
        """The camera's (H, W, 3) uint8 frame (its time is added to ``render_seconds``)."""
        t0 = time.perf_counter()
        rgb = self.camera.render(self.client)
        self.render_seconds += time.perf_counter() - t0
        self.frames_rendered += 1
        return rgb

    def render_segmentation(self) -> tuple[np.ndarray, np.ndarray]:
        """Frame and the (H, W) mask of body ids (``block_ids[i]`` marks block i's pixels)."""
        rgb, seg = self.camera.render(self.client, segmentation=True)
        return rgb, seg & ((1 << 24) - 1)

    def observation(self, render: bool = True) -> dict:
        """What a policy or the expert sees at one step."""
        obs = {"ee_pose": self.ee_pose(), "finger_width": self.finger_width(),
               "block_poses": self.block_poses()}
        if render:
            obs["frame"] = self.render()
        return obs


class TabletopWorld(World):
    """A :class:`World` already holding one seed's scene (``self.scene``, ``self.task``).

    A shortcut for quick looks and setup checks: ``TabletopWorld(seed=0).render()``.
    """

    def __init__(self, seed: int = 0, ood: bool | None = None, **kwargs):
        from ttlib.sim.tasks import sample_episode_spec

        super().__init__(**kwargs)
        scene, self.task = sample_episode_spec(seed, ood, self.camera)
        self.reset(scene)
