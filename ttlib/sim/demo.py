"""One scripted demonstration: build the seed's scene, let the expert act, film every step.

This is the unit of work of the recorder and of the benchmark: a pure function of (seed, ood,
image size), so any worker process produces the same episode for the same seed.
"""
from __future__ import annotations

import numpy as np

from ttlib.data.episodes import Episode
from ttlib.sim import metrics
from ttlib.sim.expert import ScriptedExpert
from ttlib.sim.scene import Scene
from ttlib.sim.tasks import (Task, check_task, deictic_prompt, goal_position, regular_prompt,
                             sample_episode_spec, second_task_spec, twin_task_spec)
from ttlib.sim.world import World

SIM_VERSION = 1   # bump when the world, the expert or the episode contents change
IK_TOLERANCE = 0.005   # metres: an IK solution further than this from its target is a failure


def recording_config(camera, control_hz: int, physics_hz: int, ood: bool | None, noise=None,
                     second_task: bool = False, twin_task: bool = False) -> dict:
    """What makes two recordings comparable: a folder holds episodes of one configuration only.

    ``ood`` is the recording's OOD mode (None: by seed range; True / False: forced). ``noise`` (a
    :class:`ttlib.sim.perturb.NoiseSettings`) marks perturbed demonstrations and their noise;
    ``second_task`` marks demonstrations of each seed's second task (``tasks.second_task_spec``),
    ``twin_task`` those of its twin task (``tasks.twin_task_spec``).
    """
    out = {"sim_version": SIM_VERSION, "image_hw": [camera.height, camera.width],
           "control_hz": int(control_hz), "physics_hz": int(physics_hz),
           "camera": {"eye": [float(v) for v in camera.eye],
                      "target": [float(v) for v in camera.target], "fov_y": float(camera.fov_y)},
           "ood": ood}
    if noise is not None:
        out.update(kind="perturbed_turn" if noise.turn_delay_max else "perturbed", noise=noise.to_dict())
    if second_task:
        out.update(kind="second_task")
    if twin_task:
        out.update(kind="twin_task")
    return out


class StepFilm:
    """What an episode records each control step (the frame, the action, the arm and the blocks),
    collected as lists and packed as the Episode's arrays at the end."""

    def __init__(self, render: bool = True):
        self.render = render
        self.frames, self.actions, self.ee, self.grip, self.width, self.poses = [], [], [], [], [], []

    def add(self, obs: dict, action) -> None:
        if self.render:
            self.frames.append(obs["frame"])
        self.actions.append(action)
        self.ee.append(obs["ee_pose"])
        self.width.append(obs["finger_width"])
        self.poses.append(obs["block_poses"])
        self.grip.append(action[6])

    def arrays(self, camera, n_blocks: int) -> dict:
        """The Episode's array fields (right shapes even when no step was recorded)."""
        return {"frames": np.asarray(self.frames, dtype=np.uint8).reshape(-1, camera.height, camera.width, 3),
                "actions": np.asarray(self.actions, np.float32).reshape(-1, 7),
                "ee_pose": np.asarray(self.ee, np.float32).reshape(-1, 7),
                "gripper": np.asarray(self.grip, np.float32),
                "finger_width": np.asarray(self.width, np.float32),
                "block_poses": np.asarray(self.poses, np.float32).reshape(-1, n_blocks, 7)}


def run_expert_episode(world: World, seed: int, ood: bool | None = None, scene: Scene | None = None,
                       task: Task | None = None, render: bool = True,
                       config_ood: bool | None = None, noise=None,
                       second_task: bool = False, twin_task: bool = False) -> tuple[Episode, str | None]:
    """Run the expert on one scene; returns the episode and None, or the episode and why it failed.

    ``ood=None``: the scene is OOD iff the seed lies in the ood_test range. A given ``scene`` and
    ``task`` replace the seed's own (they are checked first: ValueError before anything runs).
    A failure is an expert failure (a phase that did not converge, a missed or dropped block), or an
    episode that misses the paper's success, or whose block does not end at its goal.
    ``noise`` (a :class:`ttlib.sim.perturb.NoiseSettings`): execute the expert's actions with
    seeded noise while recording its clean ones (a perturbed, DART-style demonstration).
    ``second_task``: run the seed's second task (same scene, another block picked; see
    ``tasks.second_task_spec``), a failure if the scene has none. ``twin_task``: run the seed's twin
    task (same scene, the block of the pick's colour and the other shape; ``tasks.twin_task_spec``),
    a failure if the scene has none.
    """
    if second_task:
        scene, task = second_task_spec(seed, ood, world.camera)
        if task is None:
            return None, "the scene has no feasible task that picks another block"
    if twin_task:
        scene, task = twin_task_spec(seed, ood, world.camera)
        if task is None:
            return None, "the pick has no colour twin, or no feasible task picks it"
    if scene is None or task is None:
        s_scene, s_task = sample_episode_spec(seed, ood, world.camera)
        scene, task = scene or s_scene, task or s_task
    check_task(scene, task, world.camera)
    goal = goal_position(scene, task, world.camera)
    world.reset(scene)
    expert = ScriptedExpert(scene, task, world.camera)
    film = StepFilm(render)
    perturb = None
    if noise is not None:
        from ttlib.sim.perturb import ActionNoise

        perturb = ActionNoise(seed, noise).perturb
    worst_ik = 0.0
    while not expert.done:
        obs = world.observation(render=render)
        action = expert.act(obs)
        film.add(obs, action)                      # the label: always the expert's own action
        world.step(action if perturb is None else perturb(action, expert.phase))
        worst_ik = max(worst_ik, world.robot.ik_error)
    poses_arr = np.asarray(film.poses)
    ok = metrics.episode_success(poses_arr, task.pick, goal, task.kind)
    final = metrics.place_success(world.block_poses()[None, task.pick, :3], goal, task.kind)
    failure = expert.failed
    if failure is None and worst_ik > IK_TOLERANCE:
        failure = f"IK could not reach a commanded pose ({100 * worst_ik:.1f} cm off)"
    if failure is None and not ok["success"]:
        failure = f"missed the paper's success ({ok})"
    if failure is None and not final:
        failure = "the block did not stay at its goal"
    cam = world.camera
    gs, gr = expert.grasp_step, expert.release_step
    gesture = {"pick_frame": gs, "place_frame": gr,
               "pick_px": None if gs is None else list(cam.project(poses_arr[gs, task.pick, :3])),
               "place_px": None if gr is None else list(cam.project(poses_arr[gr, task.pick, :3]))}
    ep = Episode(
        **film.arrays(cam, len(scene.blocks)), prompt=regular_prompt(scene, task, cam),
        deictic_prompt=deictic_prompt(task), task=task.to_dict(), scene=scene.to_dict(),
        gesture=gesture, camera=cam.to_dict(), seed=int(seed), ood=bool(scene.ood),
        success={k: bool(v) for k, v in ok.items()}, goal=[float(v) for v in goal],
        config=recording_config(cam, world.control_hz, world.physics_hz, config_ood, noise,
                                second_task))
    return ep, failure
