""""Put this there": one held-out scene, two points and a few words, an imagined plan, DiVA doing it.

The pipeline of notebook 07 and of ``python -m ttlib demo``, as plain functions (no widgets: the
widget in :mod:`ttlib.widgets.clicker` only calls these):

* :func:`new_scene` ``(seed, ood)``: the scene's first frame, its own task's two points (where the
  picked block starts and where its centre should end up, in frame pixels) and its prompts;
* :func:`imagine` ``(first_frame, prompt, points, model)``: the video plan and its seconds;
* :func:`execute` ``(scene, plan, points)``: DiVA acts on the plan in pybullet; the rollout's
  frames, the pick / place verdicts (the paper's rules) and its seconds;
* :func:`judge_plan`: whether the plan does what the points ask (``ttlib.eval.alignment.judge``);
* :func:`demo_gif`: the first frame with the two points (red "this", green "there"), the plan and
  the rollout, side by side, as one GIF.

Points are ``(x, y)`` in the 64 x 96 frame, pixel centres at integers (as ``Camera.project``).

Two video models can imagine the plan:

* ``"VLG"`` (vision + language + gesture): the points are the gesture, and the prompt may be the
  deictic "put this to there" (``data_samples/checkpoints/vdm_VLG``);
* ``"VL"`` (vision + language): the points are drawn but the model does not see them; only the
  prompt's words say which block goes where (``data_samples/checkpoints/vdm_VL``).

``model=None`` takes V+L+G where its checkpoint exists and V+L otherwise (:func:`choose_model`).

What the points ask for (:func:`target_of`): "this" picks the block whose image centre is nearest
(within ``PICK_RADIUS_PX``); "there" on another block means stacking on it, anywhere else the table
spot under it. Left at the scene's own task's points, it is exactly that task.

Command line::

    python -m ttlib demo [--seed S] [--ood] [--prompt P] [--this X,Y --there X,Y] [--out DIR]
                         [--model VLG|VL]

writes ``DIR/demo_<seed>_<in|ood>.gif`` and ``.json`` (prompt, points, the judge's verdict on the
plan, pick / place, timings); bad input exits with code 2 and says what to pass instead.
"""
from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

MODEL_CHOICES = ("VLG", "VL")
MODEL_NAMES = {"VLG": "V+L+G", "VL": "V+L"}
CHECKPOINTS = {"VLG": "vdm_VLG", "VL": "vdm_VL"}            # under data_samples/checkpoints/
TRAIN_STAGES = {"VLG": "train_vdm_VLG", "VL": "train_vdm_VL"}
HELD_OUT = ("test", "ood_test")                            # the splits no model has trained on
PICK_RADIUS_PX = 6.0     # "this" within this of a block's image centre picks it (a block is ~9 px wide)
STACK_RADIUS_PX = 5.0    # "there" within this of another block's centre or top stacks on it
OWN_TASK_PX = 2.0        # both points within this of the scene's own task's: that task
RED, GREEN = (230, 30, 30), (30, 210, 60)


class DemoError(ValueError):
    """Bad input to the demo (a point, a seed, a prompt, a model): the message says what to pass."""


class MissingCheckpoint(DemoError, FileNotFoundError):
    """A model's checkpoint is not there; the message names the stage that makes it."""


def image_hw() -> tuple[int, int]:
    """(H, W) of the frames: the profile's camera (64 x 96)."""
    from ttlib import config

    return tuple(config.profile().sim.image_hw)


# -- input checks ---------------------------------------------------------------------------------
def check_seed(seed, ood: bool | None = None) -> tuple[int, bool, str]:
    """(seed, ood, split) of a scene seed. ``ood=None``: OOD iff the seed is in the ood_test range;
    True / False: that kind of scene from the seed (OOD: four identical blocks)."""
    from ttlib import config

    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)):
        try:
            seed = int(str(seed).strip())
        except ValueError:
            raise DemoError(f"a seed is a whole number, got {seed!r}; try {config.SEED_RANGES['test'][0]} "
                            f"(a held-out test scene)") from None
    seed = int(seed)
    try:
        split = config.split_of_seed(seed)
    except ValueError:
        ranges = ", ".join(f"{k} {lo}:{hi}" for k, (lo, hi) in config.SEED_RANGES.items())
        raise DemoError(f"seed {seed} is in no seed range ({ranges}); pick a held-out one, e.g. "
                        f"{config.SEED_RANGES['test'][0]} (in distribution) or "
                        f"{config.SEED_RANGES['ood_test'][0]} (OOD)") from None
    return seed, (split == "ood_test") if ood is None else bool(ood), split


def check_point(point, name: str = "point", hw: tuple[int, int] | None = None) -> tuple[float, float]:
    """An (x, y) frame pixel as two floats, or DemoError saying where the frame's pixels lie."""
    h, w = hw or image_hw()
    try:
        if isinstance(point, (str, bytes)):
            raise TypeError
        x, y = (float(v) for v in point)
    except (TypeError, ValueError):
        raise DemoError(f"{name} must be an (x, y) pair of numbers, e.g. (40, 30), got {point!r}") from None
    if not (np.isfinite(x) and np.isfinite(y)):
        raise DemoError(f"{name} must be finite, got {(x, y)}")
    if not (0 <= x <= w - 1 and 0 <= y <= h - 1):
        raise DemoError(f"{name} ({x:g}, {y:g}) is outside the {w} x {h} frame: x must lie in 0..{w - 1} "
                        f"and y in 0..{h - 1}")
    return x, y


def check_points(points, hw: tuple[int, int] | None = None) -> tuple[tuple[float, float], tuple[float, float]]:
    """("this", "there"): two checked points; DemoError when fewer than two are given."""
    if points is None or len(points) < 2 or any(p is None for p in points[:2]):
        have = 0 if points is None else sum(p is not None for p in points[:2])
        raise DemoError(f"a plan needs two points, 'this' (the block) and 'there' (where it goes); "
                        f"{have} given")
    if len(points) > 2:
        raise DemoError(f"give two points, 'this' and 'there', got {len(points)}")
    return check_point(points[0], "'this'", hw), check_point(points[1], "'there'", hw)


def parse_point(text: str, name: str) -> tuple[float, float]:
    """``"40,30"`` -> (40.0, 30.0) (the command line's --this / --there)."""
    parts = str(text).replace(" ", "").split(",")
    if len(parts) != 2:
        raise DemoError(f"--{name} must look like X,Y (frame pixels, e.g. --{name} 40,30), got {text!r}")
    try:
        return check_point([float(v) for v in parts], f"--{name}")
    except ValueError as e:
        if isinstance(e, DemoError):
            raise
        raise DemoError(f"--{name} must look like X,Y with numbers, got {text!r}") from None


def check_prompt(prompt) -> str:
    if not isinstance(prompt, str) or not prompt.strip():
        raise DemoError("the prompt is empty: type an instruction, e.g. 'put this to there' (V+L+G) or "
                        "'put the red cube to the left of the blue cylinder' (V+L)")
    return prompt.strip()


# -- the video models -----------------------------------------------------------------------------
def checkpoint_file(choice: str) -> Path:
    from ttlib import config

    return config.DATA_SAMPLES / "checkpoints" / CHECKPOINTS[check_choice(choice)] / "checkpoint.pt"


def check_choice(choice: str) -> str:
    if choice not in MODEL_CHOICES:
        raise DemoError(f"the model is one of {', '.join(MODEL_CHOICES)} (V+L+G or V+L), got {choice!r}")
    return choice


def model_available(choice: str) -> bool:
    return checkpoint_file(choice).is_file()


def check_model(choice: str) -> str:
    """The choice, or MissingCheckpoint naming the stage that trains it."""
    path = checkpoint_file(choice)
    if not path.is_file():
        from ttlib import config

        raise MissingCheckpoint(
            f"the {MODEL_NAMES[choice]} video model has no checkpoint at {config.repo_relative(path)}: "
            f"train it with `python -m ttlib reproduce --stages {TRAIN_STAGES[choice]}`"
            + (", or pick the V+L model (model 'VL')" if choice == "VLG" else ""))
    return choice


def choose_model(choice: str | None = None) -> tuple[str, str | None]:
    """(model, notice): the given choice (checked), or V+L+G where its checkpoint exists, else V+L
    with a notice that says so."""
    if choice is not None:
        return check_model(check_choice(choice)), None
    if model_available("VLG"):
        return "VLG", None
    return check_model("VL"), ("notice: no V+L+G checkpoint (data_samples/checkpoints/vdm_VLG) yet, so the "
                               "V+L model imagines the plan; it does not see the points, only the words "
                               f"(train V+L+G with `python -m ttlib reproduce --stages {TRAIN_STAGES['VLG']}`)")


def load_video_model(choice: str):
    """(model, autoencoder) of a choice, loaded once per process."""
    from ttlib.vdm import sampling

    check_model(check_choice(choice))
    model, ae = sampling.default_model(CHECKPOINTS[choice]), sampling.default_autoencoder()
    from ttlib.text import encode_tokens

    encode_tokens(["warm up"], max_length=model.settings.get("text_len", 24))   # the text encoder loads here, once
    return model, ae


def default_prompt(scene: "DemoScene", choice: str) -> str:
    """What the prompt box starts with: "put this to there" for V+L+G (the points say the rest),
    the scene's own task in words for V+L (it sees no points)."""
    return scene.deictic_prompt if choice == "VLG" else scene.prompt


# -- scenes ---------------------------------------------------------------------------------------
@dataclass
class DemoScene:
    """One scene of the demo: its seed, the first frame, its own task's points and prompts."""

    seed: int
    ood: bool
    split: str
    scene: object                  # ttlib.sim.scene.Scene
    task: object                   # ttlib.sim.tasks.Task: the scene's own task
    camera: object                 # ttlib.sim.camera.Camera
    first_frame: np.ndarray        # (H, W, 3) uint8
    pick_px: tuple[float, float]   # the own task's "this": the picked block's image centre
    place_px: tuple[float, float]  # its "there": where the block's centre should end up
    prompt: str                    # "put the red cube to the left of the blue cylinder"
    deictic_prompt: str            # "put this to there"

    @property
    def points(self) -> tuple[tuple[float, float], tuple[float, float]]:
        return self.pick_px, self.place_px

    @property
    def held_out(self) -> bool:
        return self.split in HELD_OUT


def make_world():
    """A simulator at the profile's camera size and rates (close it with ``.close()``)."""
    from ttlib.eval.rollout import make_world as _make_world

    return _make_world()


def new_scene(seed, ood: bool | None = None, world=None) -> DemoScene:
    """The scene of ``seed`` (``ood`` as in :func:`check_seed`), rendered in ``world`` (or a new one)."""
    from ttlib.eval.alignment import intent_from_task
    from ttlib.sim.tasks import deictic_prompt, regular_prompt, sample_episode_spec

    seed, ood, split = check_seed(seed, ood)
    own = world is None
    world = world or make_world()
    try:
        cam = world.camera
        scene, task = sample_episode_spec(seed, ood, cam)
        world.reset(scene)
        frame = np.asarray(world.observation(render=True)["frame"], np.uint8)
    finally:
        if own:
            world.close()
    intent = intent_from_task(scene, task, cam)
    return DemoScene(seed=seed, ood=bool(scene.ood), split=split, scene=scene, task=task, camera=cam,
                     first_frame=frame, pick_px=_round_px(intent.pick_px), place_px=_round_px(intent.goal_px),
                     prompt=regular_prompt(scene, task, cam), deictic_prompt=deictic_prompt(task))


def _round_px(p) -> tuple[float, float]:
    return (round(float(p[0]), 1), round(float(p[1]), 1))


# -- what the points ask for ----------------------------------------------------------------------
@dataclass
class Target:
    """The task two points ask for: ``task`` (pick, reference, relation), the picked block's 3D
    ``goal``, the judge's ``intent``, whether it is the scene's own task, and a sentence."""

    task: object
    goal: np.ndarray
    intent: object
    own_task: bool
    words: str


def table_point(camera, px, height: float) -> np.ndarray:
    """The 3D point at ``height`` above the table that the camera sees at pixel ``px``."""
    K_inv = np.linalg.inv(camera.intrinsics)
    ext = camera.extrinsics
    ray = ext[:3, :3].T @ (K_inv @ np.array([px[0], px[1], 1.0]))
    eye = np.asarray(camera.eye, dtype=float)
    if abs(ray[2]) < 1e-9:
        raise DemoError(f"pixel {px} looks parallel to the table")
    return eye + (height - eye[2]) / ray[2] * ray


def target_of(scene: DemoScene, points) -> Target | None:
    """What ``points`` ("this", "there") ask of ``scene`` (see the module docstring); None when
    "this" lies on no block (nothing to pick, so nothing to judge)."""
    from ttlib.eval.alignment import intent_from_task
    from ttlib.sim.scene import BLOCK_RADIUS, BLOCK_SIZE
    from ttlib.sim.tasks import Task, goal_position

    this, there = check_points(points, scene.first_frame.shape[:2])
    cam, sc = scene.camera, scene.scene
    scale = cam.width / 96
    if max(np.hypot(*np.subtract(this, scene.pick_px)), np.hypot(*np.subtract(there, scene.place_px))) \
            <= OWN_TASK_PX * scale:
        task = scene.task
        return Target(task, goal_position(sc, task, cam), intent_from_task(sc, task, cam), True,
                      f"the scene's own task: {scene.prompt}")
    centres = np.asarray(cam.project(sc.positions()))
    tops = np.asarray(cam.project(sc.positions() + np.array([0.0, 0.0, BLOCK_SIZE])))
    d_pick = np.hypot(*(centres - np.asarray(this)).T)
    pick = int(np.argmin(d_pick))
    if d_pick[pick] > PICK_RADIUS_PX * scale:
        return None
    d_there = np.minimum(np.hypot(*(centres - np.asarray(there)).T), np.hypot(*(tops - np.asarray(there)).T))
    d_there[pick] = np.inf
    ref = int(np.argmin(d_there))
    name = sc.blocks[pick].name
    if d_there[ref] <= STACK_RADIUS_PX * scale:
        task = Task("on_top_of", pick, ref)
        goal = goal_position(sc, task, cam)
        words = f"stack the {name} on the {sc.blocks[ref].name}"
    else:
        goal = table_point(cam, there, BLOCK_RADIUS)
        others = [i for i in range(len(sc.blocks)) if i != pick]
        ref = min(others, key=lambda i: np.linalg.norm(sc.positions()[i, :2] - goal[:2]))
        task = Task("left_of", pick, ref)     # a near task: only its kind counts for the rules
        words = f"put the {name} at ({there[0]:.0f}, {there[1]:.0f})"
    intent = dataclasses.replace(intent_from_task(sc, task, cam), goal_px=tuple(map(float, cam.project(goal))))
    return Target(task, goal, intent, False, words)


# -- imagining ------------------------------------------------------------------------------------
@dataclass
class Imagined:
    plan: np.ndarray        # (T, H, W, 3) uint8, frame 0 the first frame
    seconds: float
    model: str              # "VLG" or "VL"
    prompt: str
    points: tuple
    steps: int              # Heun steps of the sampler


def sampler_steps() -> int:
    """The profile's Heun steps (the ci profile uses fewer)."""
    from ttlib import config

    return int(config.profile().vdm.sampler.steps)


def imagine(first_frame, prompt: str, points, model: str = "VL", seed: int = 0,
            steps: int | None = None, progress: bool = False) -> Imagined:
    """The plan for ``prompt`` and ``points`` from ``first_frame`` (64 x 96 x 3 uint8) by the
    ``model`` choice ("VLG": the points are the gesture; "VL": the model sees only the words).
    Every input is checked before any model loads."""
    from ttlib import config
    from ttlib.vdm import generate

    frame = np.asarray(first_frame)
    hw = image_hw()
    if frame.shape != (*hw, 3) or frame.dtype != np.uint8:
        raise DemoError(f"the first frame must be {hw[0]} x {hw[1]} x 3 uint8 (a camera frame), got "
                        f"{frame.shape} {frame.dtype}")
    this, there = check_points(points, hw)
    prompt = check_prompt(prompt)
    choice = check_model(check_choice(model))
    steps = int(steps or sampler_steps())
    net, ae = load_video_model(choice)             # once per process; not in the plan's seconds
    t0 = time.perf_counter()
    sampler = config.profile().vdm.sampler
    kwargs = {"gesture": (this, there)} if choice == "VLG" else {}
    plan = generate(frame, prompt, steps=steps, seed=int(seed), guidance=tuple(sampler.guidance),
                    model=net, autoencoder=ae, progress=progress, **kwargs)
    return Imagined(np.asarray(plan, np.uint8), time.perf_counter() - t0, choice, prompt, (this, there), steps)


def judge_plan(scene: DemoScene, plan, points) -> dict:
    """``{"aligned": bool | None, "reason": str, "target": words}``: the judge's verdict on whether
    the plan moves the block under "this" to "there", the others staying."""
    from ttlib.eval.alignment import judge

    target = target_of(scene, points)
    if target is None:
        return {"aligned": None, "reason": "'this' is on no block: nothing to judge", "target": None}
    v = judge(np.asarray(plan), target.intent)
    return {"aligned": bool(v.aligned), "reason": v.reason, "target": target.words}


# -- executing ------------------------------------------------------------------------------------
@dataclass
class Executed:
    frames: np.ndarray      # (steps + 1, H, W, 3) uint8
    pick: bool | None       # the paper's rules for the block under "this" (None: no block there)
    place: bool | None
    success: bool | None
    steps: int
    reason: str
    seconds: float
    target: str | None = None
    trajectory: np.ndarray = field(default=None, repr=False)


_POLICY: dict = {}


def video_method(model: str) -> str:
    """The benchmark row whose plans a demo ``model`` ("VLG" or "VL") makes: "video-vlg" / "video-vl"."""
    return f"video-{check_choice(model).lower()}"


def diva_policy(model: str = "VLG"):
    """The DiVA that acts on the plans of video ``model`` ("VLG" or "VL") in the benchmark, the one
    tuned on imagined plans (data_samples/checkpoints/diva_plans), loaded once per process."""
    from ttlib.eval.rollout import resolve_checkpoint
    from ttlib.policy import load_policy

    try:
        path = resolve_checkpoint(video_method(model))
    except FileNotFoundError as e:
        raise MissingCheckpoint(str(e)) from None
    if path not in _POLICY:
        _POLICY[path] = load_policy(path)
    return _POLICY[path]


def plan_runner(plan, model: str = "VLG"):
    """A DiVA runner whose goal frames come from ``plan`` (no expert demonstration is run), turning
    the hand as the benchmark's row for the same video ``model`` does (its chosen yaw control)."""
    from ttlib.eval.rollout import DiVARunner, chosen_yaw_control

    class PlanRunner(DiVARunner):
        def plan_frames(self, first_frame, info):
            return plan

    runner = PlanRunner(diva_policy(model), "diva-plan", plan_fn=lambda *a: plan)
    runner.demo = None
    chosen = chosen_yaw_control(video_method(model), "diva")
    if chosen is not None:
        runner.yaw_control = chosen
    return runner


def execute(scene: DemoScene, plan, points=None, world=None, max_steps: int | None = None,
            model: str = "VLG") -> Executed:
    """DiVA acts on ``plan`` in ``scene`` (a new world unless one is given); the paper's pick and
    place rules score the block under "this" against the goal "there" asks for (``points``:
    default the scene's own task's). The loop is the benchmark's (``ttlib.eval.rollout``): each
    chunk of actions open loop, at most ``max_steps`` control steps (the profile's), stopping a
    few steps after the first success. ``model`` ("VLG" or "VL", the one that made the plan) sets
    how DiVA turns the hand, as in that model's benchmark row."""
    from ttlib import config
    from ttlib.eval.rollout import EpisodeInfo, SuccessWatch, check_chunk

    plan = np.asarray(plan)
    hw = image_hw()
    if plan.ndim != 4 or plan.shape[1:] != (*hw, 3) or plan.dtype != np.uint8 or len(plan) < 2:
        raise DemoError(f"a plan is (T, {hw[0]}, {hw[1]}, 3) uint8 frames (T >= 2), got {plan.shape} {plan.dtype}")
    points = scene.points if points is None else check_points(points, hw)
    target = target_of(scene, points)
    roll = config.profile().rollout
    max_steps = int(max_steps or roll.max_steps)
    runner = plan_runner(plan, model)
    own = world is None
    world = world or make_world()
    import torch

    threads = torch.get_num_threads()
    # one thread for DiVA's small forward passes: 100 steps took 3.3 s (1.6 CPU s) on one thread
    # against 8.3 s (5.8 CPU s) on two, on a 2-core machine shared with other jobs
    torch.set_num_threads(1)
    t0 = time.perf_counter()
    try:
        config.seed_everything(scene.seed)
        world.reset(scene.scene)
        obs = world.observation(render=True)
        frames = [obs["frame"]]
        task = target.task if target is not None else scene.task
        goal = target.goal if target is not None else np.zeros(3)
        info = EpisodeInfo(seed=scene.seed, ood=scene.ood, prompt=scene.prompt,
                           deictic_prompt=scene.deictic_prompt, goal=goal, camera=world.camera)
        watch = SuccessWatch(obs["block_poses"][task.pick, :3], goal, task.kind, roll.stop_after_success)
        runner.reset(scene.scene, task, obs["frame"], info)
        steps, reason = 0, None
        while steps < max_steps and not (target is not None and watch.done):
            chunk, bad = check_chunk(runner.act(obs))
            if bad:
                reason = f"the policy failed at step {steps}: {bad}"
                break
            for action in chunk:
                world.step(runner.step_action(action, world.ee_pose()))
                steps += 1
                watch.add(world.block_poses()[task.pick, :3])
                frames.append(world.render())
                if steps >= max_steps or (target is not None and watch.done):
                    break
            obs = world.observation(render=True)
    finally:
        torch.set_num_threads(threads)
        if own:
            world.close()
    seconds = time.perf_counter() - t0
    frames = np.asarray(frames, np.uint8)
    if target is None:
        return Executed(frames, None, None, None, steps, reason or "'this' is on no block: nothing to score",
                        seconds, None, np.asarray(watch.traj, np.float32))
    s = watch.scores()
    if reason is None:
        reason = (f"succeeded at step {watch.first_success}" if s["success"]
                  else f"no success within {max_steps} steps")
    return Executed(frames, bool(s["pick"]), bool(s["place"]), bool(s["success"]), steps, reason, seconds,
                    target.words, np.asarray(watch.traj, np.float32))


# -- pictures -------------------------------------------------------------------------------------
def draw_points(frame, points=(), scale: int = 1) -> np.ndarray:
    """The frame ``scale`` times larger (nearest neighbour) with "this" as a red ring and "there" as
    a green one; ``points``: up to two (x, y) frame pixels (None for one not given yet)."""
    from PIL import Image, ImageDraw

    a = np.asarray(frame, np.uint8)
    if scale > 1:
        a = a.repeat(scale, 0).repeat(scale, 1)
    img = Image.fromarray(a)
    draw = ImageDraw.Draw(img)
    r = max(4, int(round(2.5 * scale)))
    width = max(1, scale // 2)
    for p, colour in zip(points or (), (RED, GREEN)):
        if p is None:
            continue
        cx, cy = (p[0] + 0.5) * scale, (p[1] + 0.5) * scale      # pixel centre on the enlarged image
        # a dark rim under the ring, so that red shows on a red block and green on a green one
        draw.ellipse([cx - r - 1, cy - r - 1, cx + r + 1, cy + r + 1], outline=(20, 20, 20), width=width + 2)
        draw.ellipse([cx - r, cy - r, cx + r, cy + r], outline=colour, width=width)
        d = max(1, scale // 2)
        draw.rectangle([cx - d, cy - d, cx + d, cy + d], fill=colour)
    return np.asarray(img)


def png_bytes(image) -> bytes:
    import io

    from PIL import Image

    buf = io.BytesIO()
    Image.fromarray(np.asarray(image, np.uint8)).save(buf, format="PNG")
    return buf.getvalue()


def _label(panel: np.ndarray, text: str, height: int = 14) -> np.ndarray:
    """The panel with a white strip above it holding ``text``."""
    from PIL import Image, ImageDraw

    strip = Image.new("RGB", (panel.shape[1], height), (255, 255, 255))
    ImageDraw.Draw(strip).text((2, 1), text, fill=(0, 0, 0))
    return np.concatenate([np.asarray(strip), panel], axis=0)


def demo_frames(first_frame, points, plan=None, rollout=None, scale: int = 2,
                titles=("this & there", "plan", "DiVA in pybullet"), every: int = 2,
                hold: int = 8) -> np.ndarray:
    """The GIF's frames: three panels side by side, the first frame with the points, the plan
    (stretched over the rollout's length, so the two play together) and the rollout (every
    ``every``-th step); the last frame held ``hold`` more times. Without a rollout: the plan alone."""
    still = _label(draw_points(first_frame, points, scale), titles[0])
    panels = []
    n_roll = 0 if rollout is None else len(rollout[::every])
    n = max(n_roll, 0 if plan is None else len(plan), 1)
    gap = np.full((still.shape[0], 4, 3), 255, np.uint8)
    for t in range(n):
        row = [still]
        if plan is not None:
            k = min(len(plan) - 1, t * len(plan) // n)
            row += [gap, _label(draw_points(plan[k], (), scale), titles[1])]
        if rollout is not None:
            r = np.asarray(rollout)[::every]
            row += [gap, _label(draw_points(r[min(t, len(r) - 1)], (), scale), titles[2])]
        panels.append(np.concatenate(row, axis=1))
    panels += [panels[-1]] * hold
    return np.asarray(panels, np.uint8)


def demo_gif(first_frame, points, plan=None, rollout=None, path=None, fps: float = 5, **kw) -> bytes:
    """:func:`demo_frames` as GIF bytes, also written to ``path`` when given."""
    from ttlib.widgets.video import gif_bytes

    data = gif_bytes(demo_frames(first_frame, points, plan, rollout, **kw), fps=fps, scale=1)
    if path is not None:
        Path(path).parent.mkdir(parents=True, exist_ok=True)
        Path(path).write_bytes(data)
    return data


# -- the command line -----------------------------------------------------------------------------
def build_parser() -> argparse.ArgumentParser:
    from ttlib import config

    lo, hi = config.SEED_RANGES["test"]
    olo, ohi = config.SEED_RANGES["ood_test"]
    ap = argparse.ArgumentParser(prog="python -m ttlib demo", description=__doc__.split("\n")[0])
    ap.add_argument("--seed", default=None,
                    help=f"the scene: a held-out seed, {lo}:{hi} in distribution or {olo}:{ohi} OOD "
                         f"(default {lo}, or {olo} with --ood)")
    ap.add_argument("--ood", action="store_true", help="an out-of-distribution scene (four identical blocks)")
    ap.add_argument("--prompt", default=None,
                    help="the instruction (default: 'put this to there' for V+L+G, the task in words for V+L)")
    ap.add_argument("--this", default=None, help="X,Y: the block to move, in frame pixels (default: the "
                                                 "scene's own task's)")
    ap.add_argument("--there", default=None, help="X,Y: where it goes (default: the scene's own task's)")
    ap.add_argument("--model", default=None, choices=MODEL_CHOICES,
                    help="the video model (default VLG where its checkpoint exists, else VL)")
    ap.add_argument("--out", default=None, help="folder for the GIF and the JSON (default runs/demo)")
    return ap


def run(seed=None, ood: bool = False, prompt: str | None = None, this=None, there=None,
        model: str | None = None, out=None, say=print) -> dict:
    """The command's work: returns the JSON record (also written, with the GIF, under ``out``)."""
    import torch

    from ttlib import config

    t_all, cpu_all = time.perf_counter(), time.process_time()
    if (this is None) != (there is None):
        raise DemoError("give both --this X,Y and --there X,Y, or neither (the scene's own task's points)")
    if seed is None:
        seed = config.SEED_RANGES["ood_test" if ood else "test"][0]
    seed, ood_flag, split = check_seed(seed, True if ood else None)
    if prompt is not None:
        prompt = check_prompt(prompt)
    choice, notice = choose_model(model)
    diva_policy(choice)                                        # a missing DiVA fails before any work
    if notice:
        say(notice)
    if split not in HELD_OUT:
        say(f"notice: seed {seed} is a {split} seed, not held out: the models have seen scenes of this range")
    torch.set_num_threads(config.num_threads())
    t = time.perf_counter()
    load_video_model(choice)
    load_s = time.perf_counter() - t
    world = make_world()
    try:
        t = time.perf_counter()
        scene = new_scene(seed, ood_flag, world)
        scene_s = time.perf_counter() - t
        points = scene.points if this is None else (tuple(this), tuple(there))
        points = check_points(points)
        prompt = prompt or default_prompt(scene, choice)
        if choice == "VL" and this is not None:
            say("notice: the V+L model does not see the points; its plan follows the prompt's words")
        say(f"scene {seed} ({'OOD' if scene.ood else 'in distribution'}): {scene.prompt}")
        say(f"imagining with {MODEL_NAMES[choice]}: {prompt!r}, this {points[0]}, there {points[1]} ...")
        cpu = time.process_time()
        im = imagine(scene.first_frame, prompt, points, choice, seed=seed)
        imagine_cpu = time.process_time() - cpu
        verdict = judge_plan(scene, im.plan, points)
        say(f"  plan: {len(im.plan)} frames in {im.seconds:.1f} s; the judge: "
            f"{'aligned' if verdict['aligned'] else 'not aligned' if verdict['aligned'] is False else 'not judged'}"
            f" ({verdict['reason']})")
        say("executing the plan with DiVA in pybullet ...")
        cpu = time.process_time()
        ex = execute(scene, im.plan, points, world, model=im.model)
        execute_cpu = time.process_time() - cpu
    finally:
        world.close()
    say(f"  pick {ex.pick}, place {ex.place}: {ex.reason} ({ex.steps} steps, {ex.seconds:.1f} s)")
    out = Path(out) if out is not None else config.RUNS / "demo"
    stem = out / f"demo_{seed}_{'ood' if scene.ood else 'in'}"
    t = time.perf_counter()
    demo_gif(scene.first_frame, points, im.plan, ex.frames, path=stem.with_suffix(".gif"))
    gif_s = time.perf_counter() - t
    record = {
        "seed": seed, "ood": scene.ood, "split": split, "scene_task": scene.prompt,
        "model": choice, "model_name": MODEL_NAMES[choice],
        "checkpoint": config.repo_relative(checkpoint_file(choice)),
        "prompt": prompt, "points": {"this": list(points[0]), "there": list(points[1])},
        "own_task_points": {"this": list(scene.pick_px), "there": list(scene.place_px)},
        "target": verdict["target"],
        "plan": {"frames": int(len(im.plan)), "sampler_steps": im.steps, "aligned": verdict["aligned"],
                 "judge": verdict["reason"]},
        "execution": {"pick": ex.pick, "place": ex.place, "success": ex.success, "steps": ex.steps,
                      "reason": ex.reason},
        "seconds": {"load_models": round(load_s, 2), "new_scene": round(scene_s, 2),
                    "imagine": round(im.seconds, 2), "execute": round(ex.seconds, 2),
                    "gif": round(gif_s, 2), "total": round(time.perf_counter() - t_all, 2)},
        # CPU seconds of this process (all its threads): on a machine that other jobs share, the
        # wall seconds above grow with their load, these much less
        "cpu_seconds": {"imagine": round(imagine_cpu, 2), "execute": round(execute_cpu, 2),
                        "total": round(time.process_time() - cpu_all, 2)},
        "load_average_1min": _load(),
        "profile": config.profile_name(), "threads": torch.get_num_threads(),
        "gif": config.repo_relative(str(stem.with_suffix(".gif"))),
    }
    stem.with_suffix(".json").write_text(json.dumps(record, indent=1) + "\n")
    say(f"wrote {config.repo_relative(str(stem.with_suffix('.gif')))} and "
        f"{config.repo_relative(str(stem.with_suffix('.json')))} ({record['seconds']['total']:.1f} s in all, "
        f"{record['cpu_seconds']['total']:.1f} CPU s; load average {record['load_average_1min']})")
    return record


def _load() -> float | None:
    import os

    try:
        return round(os.getloadavg()[0], 2)
    except OSError:
        return None


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    try:
        this = None if args.this is None else parse_point(args.this, "this")
        there = None if args.there is None else parse_point(args.there, "there")
        run(args.seed, args.ood, args.prompt, this, there, args.model, args.out)
    except DemoError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
