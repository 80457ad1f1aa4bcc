"""Closed-loop rollouts: a policy acts in the tabletop world and the paper's rules score it.

From the paper's appendix ("Simulation Experiment Details"): the policy's action chunk (k = 10) is
executed open loop before the policy is queried again; an episode runs for at most 250 control
steps and ends 5 steps after the first step of overall success (pick and place). Success is
measured by :mod:`ttlib.sim.metrics` on the picked block's recorded trajectory, against the goal
of the test scene's task (:func:`ttlib.sim.tasks.goal_position`).

A *policy runner* is anything with

* ``reset(scene, task, first_frame, info)``: a new episode begins (``info`` is an
  :class:`EpisodeInfo`: the prompts, the goal, the camera and, for methods that need it, the
  scripted expert's demonstration of this very scene);
* ``act(obs) -> (k, 7)`` actions, executed open loop (``obs`` is ``World.observation()``);
* optional attributes ``demo`` (``None``, ``"gesture"`` or ``"frames"``: what of the expert's own
  demonstration ``reset`` needs), ``needs_frames`` (whether ``obs`` must carry the camera frame),
  ``name``, and a ``warm_up()`` method that loads what the first episode would otherwise wait for.

:func:`make_runner` builds the course's runners by method name (:data:`METHODS`):

=============  ===================================================================================
expert         the scripted expert, closed loop (one action per query): the ceiling of the table
diva-oracle    DiVA given N ground-truth goal frames, evenly spaced through the expert's
               demonstration of the same scene (the "oracle plan")
diva-plan      DiVA given N frames of an imagined plan, ``plan_fn(first_frame, prompt, gesture)``
act-v          ACT on vision (and the gripper pose) only
act-vl         + the regular prompt (OOD scenes: with absolute adjectives, "the left green cube")
act-vlg        + the gesture image drawn from the expert demonstration's recorded gesture points
video-vl       DiVA on the shipped V+L video model's plan for the regular prompt (OOD: with the
               disambiguating adjectives)
video-vg       DiVA on the V+G model's plan for the scene's gesture points (no text)
video-vlg      DiVA on the V+L+G model's plan for the deictic prompt ("put this to there") and the
               scene's gesture points
avdc-like      DiVA on the AVDC-like baseline's plan for the regular prompt: a V+L video model in
               pixel space at 16 x 24 (``ttlib.vdm.pixel``), the paper's "AVDC + DiVA"
=============  ===================================================================================

The video methods plan once per episode, from the first frame; the gesture points are the scene's
own task in pixels (:func:`ttlib.eval.alignment.intent_from_task`: the picked block's centre and the
goal of its centre), so no expert demonstration is run. Each episode then records its plan's
verdict by the alignment judge (``plan_aligned``, ``plan_reason``) and the plan's seconds apart from
the policy's, so that a failure tells a misaligned plan from a policy that missed. A video model is
loaded once per process (:class:`VideoPlanner`), so once per worker.

A simulator error (``pybullet.error``, e.g. a lost physics server) ends that episode as a failure
with the reason (``sim_crash``); the worker builds a new world and the run goes on.

:func:`rollout_episode` runs one scene; :func:`run_rollouts` runs many in worker processes (one
simulator and one copy of the policy each).
"""
from __future__ import annotations

import logging
import pickle
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import numpy as np

log = logging.getLogger(__name__)

MAX_STEPS = 250            # the paper's rollout length (control steps)
STOP_AFTER_SUCCESS = 5     # the paper ends an episode this many steps after the first success

METHODS = ("expert", "diva-oracle", "diva-plan", "act-v", "act-vl", "act-vlg",
           "video-vl", "video-vg", "video-vlg", "avdc-like")
POLICY_KIND = {"diva-oracle": "diva", "diva-plan": "diva", "act-v": "act_v", "act-vl": "act_vl",
               "act-vlg": "act_vlg", "video-vl": "diva", "video-vg": "diva", "video-vlg": "diva",
               "avdc-like": "diva"}
# The video model of each video method, and the EpisodeInfo prompt it is given (None: no text).
VIDEO_MODEL = {"video-vl": "vdm_VL", "video-vg": "vdm_VG", "video-vlg": "vdm_VLG", "avdc-like": "avdc_like"}
VIDEO_PROMPT = {"video-vl": "prompt", "video-vg": None, "video-vlg": "deictic_prompt", "avdc-like": "prompt"}
# Video models in pixel space (ttlib.vdm.pixel): their codec comes from their own checkpoint.
PIXEL_MODELS = ("avdc_like",)
# The checkpoint folder each method loads, where it is not its kind's: the course's video rows act
# with DiVA fine-tuned on imagined plans (ttlib.policy.plan_tuning), which placed 68 of 80
# validation scenes on V+L+G plans against the shipped DiVA's 61 (notes/LOG.md); the oracle row
# and AVDC-like keep the DiVA trained on the expert's video alone.
POLICY_CHECKPOINT = {"video-vl": "diva_plans", "video-vg": "diva_plans", "video-vlg": "diva_plans"}
# The `python -m ttlib reproduce` stage that trains (and ships) each checkpoint folder.
TRAIN_STAGE = {"diva": "train_diva", "act_v": "train_act_v", "act_vl": "train_act_vl",
               "act_vlg": "train_act_vlg", "diva_plans": "train_diva_plans"}


def checkpoint_name(method: str) -> str | None:
    """The folder under data_samples/checkpoints a method's policy comes from (None: the expert)."""
    kind = POLICY_KIND.get(check_method(method))
    return None if kind is None else POLICY_CHECKPOINT.get(method, kind)


class RolloutFailure(Exception):
    """Raised by a runner when an episode cannot go on (no plan, no gesture): it ends as a failure
    with this message as its reason, instead of crashing a whole benchmark."""


# -- what a runner is told about its episode ------------------------------------------------------
@dataclass
class EpisodeInfo:
    """Everything about a test scene that a method may be given besides the live observation."""

    seed: int
    ood: bool
    prompt: str                # the regular prompt (OOD: with position adjectives)
    deictic_prompt: str        # "put this to there"
    goal: np.ndarray           # (3,) where the picked block should end up
    camera: object             # ttlib.sim.camera.Camera
    demo: object = None        # the expert's Episode of this scene, when the method asked for it
    demo_failure: str | None = None
    intent: object = None      # ttlib.eval.alignment.Intent of the scene's own task (the judge's)

    @property
    def task_gesture(self) -> tuple:
        """(pick_px, place_px) of the scene's own task: the picked block's centre and the goal of
        its centre in the first frame (what a user clicks; no demonstration needed)."""
        if self.intent is None:
            raise RolloutFailure(f"seed {self.seed}: no intent was computed for this scene")
        return tuple(map(float, self.intent.pick_px)), tuple(map(float, self.intent.goal_px))

    @property
    def gesture(self) -> dict | None:
        """The expert demo's recorded gesture points ``{"pick_px", "place_px"}`` (None: no demo)."""
        if self.demo is None:
            return None
        return {k: self.demo.gesture.get(k) for k in ("pick_px", "place_px")}


def require_gesture(info: EpisodeInfo) -> tuple:
    """(pick_px, place_px) of the demo, or RolloutFailure when the expert never grasped/released."""
    g = info.gesture
    if g is None or g["pick_px"] is None or g["place_px"] is None:
        raise RolloutFailure(f"no gesture points: the expert demo of seed {info.seed} did not "
                             f"grasp and release ({info.demo_failure})")
    return tuple(g["pick_px"]), tuple(g["place_px"])


# -- runners --------------------------------------------------------------------------------------
class ExpertRunner:
    """The scripted expert through the rollout loop: checks the loop and bounds the table from above."""

    name, demo, needs_frames = "expert", None, False

    def reset(self, scene, task, first_frame, info: EpisodeInfo) -> None:
        from ttlib.sim.expert import ScriptedExpert

        self.expert = ScriptedExpert(scene, task, info.camera)

    def act(self, obs: dict) -> np.ndarray:
        return self.expert.act(obs)[None]           # one action per query: closed loop


class PolicyRunner:
    """A trained policy (DiVA or ACT): frames and poses to tensors, the chunk back to NumPy."""

    demo, needs_frames = None, True
    extra_inputs: dict = {}                         # what a kind adds to forward(), set by reset

    def __init__(self, model, name: str, device: str = "cpu"):
        self.model, self.name, self.device = model.to(device).eval(), name, device
        self.config = model.config

    def _check_camera(self, info: EpisodeInfo) -> None:
        """The policy only works at the frame size it was trained on: say so before acting."""
        hw = (info.camera.height, info.camera.width)
        if tuple(self.config.image_hw) != hw:
            raise ValueError(f"the {self.config.kind} policy was trained on {self.config.image_hw} "
                             f"frames but the world renders {hw}")

    def _obs_tensors(self, obs: dict):
        import torch

        from ttlib.policy.inputs import MotionMemory, robot_state

        frame = torch.from_numpy(np.ascontiguousarray(obs["frame"])).permute(2, 0, 1)[None]
        ee = np.asarray(obs["ee_pose"], np.float32)
        motion = None
        if getattr(self.config, "velocity_state", False):
            # queried once per executed chunk, so the move since the last query is chunk_motion's
            self._motion = getattr(self, "_motion", None) or MotionMemory()
            motion = self._motion(ee)
        pose = robot_state(ee, obs.get("finger_width"), self.config.gripper_state, motion)[None]
        return frame.to(self.device), pose.to(self.device)

    def reset(self, scene, task, first_frame, info: EpisodeInfo) -> None:
        self._check_camera(info)
        self._motion = None             # a new episode: no previous query
        self.grasp_yaw = None           # yaw_control "head": the first query's prediction

    @property
    def yaw_control(self) -> str:
        """"chunk" or "head" (PolicyConfig.yaw_control); set ``runner.yaw_control`` to compare both."""
        return getattr(self, "_yaw_control", None) or getattr(self.config, "yaw_control", "chunk")

    @yaw_control.setter
    def yaw_control(self, value: str) -> None:
        import dataclasses

        dataclasses.replace(self.config, yaw_control=value)   # PolicyConfig's own checks
        self._yaw_control = value

    def act(self, obs: dict) -> np.ndarray:
        frame, pose = self._obs_tensors(obs)
        chunk = self.model.predict_chunk(frame, pose, **self.extra_inputs)[0].float().cpu().numpy()
        if self.yaw_control == "head" and getattr(self, "grasp_yaw", None) is None:
            self.grasp_yaw = float(self.model.predicted_grasp_yaw()[0])   # from the untouched scene
        return chunk

    def step_action(self, action: np.ndarray, ee_pose) -> np.ndarray:
        """One action of the chunk as the world takes it, at the pose it is executed from: a policy
        that predicts translations in the start frame has them turned into the hand's frame; with
        yaw_control "head" the turn goes towards the predicted grasp yaw at the expert's rate."""
        if getattr(self.config, "action_frame", "hand") == "start":
            from ttlib.policy.action_frame import start_to_hand   # here: ttlib.policy loads torch

            action = start_to_hand(action, np.asarray(ee_pose)[3:7])
        if self.yaw_control == "head" and getattr(self, "grasp_yaw", None) is not None:
            action = np.array(action, np.float32, copy=True)
            action[5] = turn_towards(self.grasp_yaw, ee_pose)
        return action


def turn_towards(yaw: float, ee_pose) -> float:
    """The action's dyaw that turns the hand towards world yaw `yaw` at the expert's rate. The
    action's turn is about the hand's axis, which points down: minus the world's yaw."""
    from ttlib.sim.expert import TURN
    from ttlib.sim.transforms import wrap_angle, yaw_of

    return float(-np.clip(wrap_angle(yaw - yaw_of(np.asarray(ee_pose)[3:7])), -TURN, TURN))


class DiVARunner(PolicyRunner):
    """DiVA with goal frames from the expert's own demonstration (``plan_fn=None``: the oracle
    plan) or from ``plan_fn(first_frame, prompt, gesture) -> (T, H, W, 3) uint8`` (an imagined
    plan). The goal tokens are encoded once per episode: the plan does not change while acting."""

    def __init__(self, model, name: str, plan_fn: Callable | None = None,
                 plan_prompt: str = "deictic_prompt", device: str = "cpu"):
        super().__init__(model, name, device)
        self.plan_fn, self.plan_prompt = plan_fn, plan_prompt
        self.demo = "frames" if plan_fn is None else "gesture"

    plan_record: dict | None = None     # the last imagined plan's verdict and seconds (reset)

    def plan_frames(self, first_frame, info: EpisodeInfo) -> np.ndarray:
        """The video plan: the demo's frames, or what plan_fn imagines from the first frame."""
        if self.plan_fn is None:
            return np.asarray(info.demo.frames)
        pick, place = require_gesture(info)
        return self.check_plan(self.plan_fn(first_frame, getattr(info, self.plan_prompt),
                                            {"pick_px": pick, "place_px": place}))

    def check_plan(self, frames) -> np.ndarray:
        """An imagined plan as (T, H, W, 3) uint8 with T >= 2, or ValueError: a plan of another
        shape is a bug in the planner, not a policy failing."""
        frames = np.asarray(frames)
        H, W = self.config.image_hw
        if frames.ndim != 4 or frames.shape[1:] != (H, W, 3) or frames.dtype != np.uint8:
            raise ValueError(f"plan_fn must return (T, {H}, {W}, 3) uint8 frames, got "
                             f"{frames.shape} {frames.dtype}")
        if len(frames) < 2:
            raise ValueError(f"plan_fn must return at least 2 frames (the live frame and where it "
                             f"goes), got {len(frames)}")
        return frames

    def record_plan(self, frames: np.ndarray, seconds: float, info: EpisodeInfo, **extra) -> None:
        """Judge an imagined plan against the scene's own task and keep it with its seconds."""
        from ttlib.eval.alignment import judge

        verdict = judge(frames, info.intent) if info.intent is not None else None
        self.plan_record = {"plan_aligned": None if verdict is None else bool(verdict.aligned),
                            "plan_reason": None if verdict is None else verdict.reason,
                            "plan_seconds": float(seconds), "plan_frames": frames, **extra}

    def reset(self, scene, task, first_frame, info: EpisodeInfo) -> None:
        import torch

        from ttlib.policy.goals import even_goal_indices

        super().reset(scene, task, first_frame, info)
        self.plan_record = None
        t0 = time.perf_counter()
        frames = self.plan_frames(first_frame, info)
        if self.plan_fn is not None and self.plan_record is None:
            self.record_plan(frames, time.perf_counter() - t0, info)
        idx = even_goal_indices(len(frames), self.config.num_goals).numpy()
        goals = torch.from_numpy(np.ascontiguousarray(frames[idx])).permute(0, 3, 1, 2)[None]
        with torch.no_grad():
            tokens = self.model.encode_goals(goals.to(self.device))
        self.extra_inputs = {"goal_tokens": tokens}


class ACTRunner(PolicyRunner):
    """An ACT baseline: vision only, + the regular prompt, + the gesture image (act_v/vl/vlg)."""

    def __init__(self, model, name: str, device: str = "cpu"):
        super().__init__(model, name, device)
        self.demo = "gesture" if model.config.kind == "act_vlg" else None

    def warm_up(self) -> None:
        """Load the text encoder now, so the first episode's time is not the encoder's load time."""
        if self.model.use_text:
            from ttlib.text import encode_tokens

            encode_tokens(["warm up"], max_length=self.config.text_len)

    def reset(self, scene, task, first_frame, info: EpisodeInfo) -> None:
        super().reset(scene, task, first_frame, info)
        extra = {}
        if self.model.use_text:
            from ttlib.text import encode_tokens

            tokens, mask = encode_tokens([info.prompt], max_length=self.config.text_len)
            extra.update(text_tokens=tokens.to(self.device), text_mask=mask.to(self.device))
        if self.model.use_gesture:
            from ttlib.policy.gesture_input import gesture_image

            pick, place = require_gesture(info)
            extra["gesture_image"] = gesture_image(self.config.image_hw, pick, place)[None].to(self.device)
        self.extra_inputs = extra


# -- planning in the loop: a shipped video model imagines the plan ---------------------------------
PLAN_CACHE_VERSION = 1      # raise it when what generate() draws changes for the same inputs
_VIDEO_CACHE: dict = {}     # (model path, base path, autoencoder path) -> (model, autoencoder)


def video_checkpoint(name: str, checkpoints_dir=None) -> Path:
    """``<checkpoints>/<name>/checkpoint.pt`` of a video model (vdm_VL, vdm_VG, vdm_VLG, the UNet a
    gesture branch joins, vdm_autoencoder, avdc_like); FileNotFoundError naming the reproduce stage."""
    path = default_checkpoint(name, checkpoints_dir)
    if not path.is_file():
        raise FileNotFoundError(f"no video model checkpoint at {path}: make it with `python -m ttlib "
                                f"reproduce --stages train_{name}`")
    return path


class VideoPlanner:
    """The plan function of a video method: ``planner(first_frame, prompt, gesture, seed)`` -> the
    plan (T, H, W, 3) uint8 by ``ttlib.vdm.generate`` with the profile's sampler settings.

    It holds only checkpoint paths (checked when it is made), so it pickles to worker processes;
    the models load on the first call or :meth:`load`, once per process (a module-level cache).
    """

    def __init__(self, name: str, checkpoints_dir=None, steps: int | None = None, cache_dir=None):
        from ttlib.vdm.sampling import GESTURE_MODELS

        if name not in VIDEO_MODEL.values():
            raise ValueError(f"unknown video model {name!r}; expected one of {sorted(VIDEO_MODEL.values())}")
        self.name, self.steps = name, steps
        # with cache_dir, each plan is kept there (keyed by everything that makes it) and a later
        # call with the same inputs reads it back: the DiVA ablations all act on the same plans
        self.cache_dir = None if cache_dir is None else Path(cache_dir)
        self._weights_digest = None
        self.gesture = name in GESTURE_MODELS
        self.pixel = name in PIXEL_MODELS
        self.paths = (video_checkpoint(name, checkpoints_dir),
                      video_checkpoint(GESTURE_MODELS[name], checkpoints_dir) if self.gesture else None,
                      None if self.pixel else video_checkpoint("vdm_autoencoder", checkpoints_dir))

    def load(self):
        """(model, autoencoder), loaded once per process; a checkpoint of the wrong kind is refused."""
        if self.paths not in _VIDEO_CACHE:
            from ttlib.vdm.training import load_autoencoder, load_video_model

            path, base, ae = self.paths
            codec = None
            if self.pixel:
                from ttlib.vdm.pixel import load_avdc_like

                model, codec = load_avdc_like(path)
            elif self.gesture:
                from ttlib.vdm.controlnet import load_gesture_model

                model = load_gesture_model(path, base=load_video_model(base))
            else:
                model = load_video_model(path)
            if ("gesture_branch" in model.settings) != self.gesture:
                raise ValueError(f"{path} holds a video model {'without' if self.gesture else 'with'} a "
                                 f"gesture branch, but {self.name} is {'a' if self.gesture else 'no'} "
                                 f"gesture model")
            want = "V" if self.name == "vdm_VG" else "VL"
            if model.mode != want:
                raise ValueError(f"{path} holds a {model.mode} video model; {self.name} needs {want}")
            _VIDEO_CACHE[self.paths] = (model.eval(), codec if self.pixel else load_autoencoder(ae))
        return _VIDEO_CACHE[self.paths]

    def __call__(self, first_frame, prompt, gesture=None, seed: int = 0) -> np.ndarray:
        from ttlib import config
        from ttlib.vdm.sampling import generate

        if gesture is not None and not self.gesture:
            raise ValueError(f"{self.name} has no gesture branch, so it takes no gesture; the gesture "
                             f"methods are video-vg and video-vlg")
        if gesture is None and self.gesture:
            raise ValueError(f"{self.name} is a gesture model: give gesture=(pick_px, place_px)")
        if gesture is not None:
            gesture = tuple(gesture.values()) if isinstance(gesture, dict) else tuple(gesture)
            if len(gesture) != 2 or any(np.shape(g) != (2,) for g in gesture):
                raise ValueError(f"a gesture is two (x, y) pixels (pick, place), got {gesture!r}")
        sampler = config.profile().vdm.sampler
        steps, guidance = int(self.steps or sampler.steps), tuple(sampler.guidance)
        cached = None if self.cache_dir is None else self.cache_dir / self.name / (
            self._cache_key(first_frame, prompt, gesture, seed, steps, guidance) + ".npy")
        if cached is not None and cached.is_file():
            return np.load(cached)
        model, ae = self.load()
        # keep_still is the course's static-camera prior for its latent models; AVDC has none, so
        # the baseline's plans are its sampler's own (None: the profile's setting)
        frames = generate(first_frame, prompt if model.mode == "VL" else None, steps=steps, seed=int(seed),
                          guidance=guidance, model=model, autoencoder=ae, gesture=gesture,
                          keep_still=False if self.pixel else None)
        if cached is not None:
            from ttlib.data.episodes import atomic_save_npy

            cached.parent.mkdir(parents=True, exist_ok=True)
            atomic_save_npy(cached, frames)      # a parallel worker never reads half a plan
        return frames

    def _cache_key(self, first_frame, prompt, gesture, seed, steps, guidance) -> str:
        """A digest of everything a plan depends on: the weights, the first frame, the prompt, the
        gesture, the seed and the sampler's settings (the profile's whole ``vdm.sampler`` section:
        the static-camera prior, churn and guidance's drop rule are read from it)."""
        import hashlib
        import json

        from ttlib import config

        if self._weights_digest is None:
            h = hashlib.sha1()
            for p in self.paths:
                if p is not None:
                    h.update(Path(p).read_bytes())
            self._weights_digest = h.hexdigest()
        h = hashlib.sha1(self._weights_digest.encode())
        h.update(np.ascontiguousarray(first_frame, dtype=np.uint8).tobytes())
        g = None if gesture is None else [[float(v) for v in pt] for pt in gesture]
        sampler = json.dumps(config.profile_dict()["vdm"]["sampler"], sort_keys=True, default=list)
        h.update(repr((PLAN_CACHE_VERSION, prompt, g, int(seed), steps, [float(v) for v in guidance],
                       sampler, self.pixel)).encode())
        return h.hexdigest()[:20]


class VideoPlanRunner(DiVARunner):
    """DiVA on a video model's plan (``video-vl``, ``video-vg``, ``video-vlg``, ``avdc-like``): the
    first frame, the method's prompt and, for gesture models, the scene's own task's points go to
    the planner once per episode; no expert demonstration is run."""

    def __init__(self, model, name: str, planner: VideoPlanner, device: str = "cpu"):
        super().__init__(model, name, planner, VIDEO_PROMPT[name] or "prompt", device)
        self.planner, self.prompt_field = planner, VIDEO_PROMPT[name]
        self.demo = None

    def warm_up(self) -> None:
        """Load the video model (and the text encoder) now, so no episode's plan seconds hold them."""
        model, _ = self.planner.load()
        if model.mode == "VL":
            from ttlib.text import encode_tokens

            encode_tokens(["warm up"])

    def plan_frames(self, first_frame, info: EpisodeInfo) -> np.ndarray:
        prompt = getattr(info, self.prompt_field) if self.prompt_field else None
        gesture = info.task_gesture if self.planner.gesture else None
        t0 = time.perf_counter()
        frames = self.check_plan(self.planner(first_frame, prompt, gesture, seed=info.seed))
        self.record_plan(frames, time.perf_counter() - t0, info, plan_prompt=prompt,
                         plan_gesture=None if gesture is None else [list(g) for g in gesture])
        return frames


# -- building runners by name ---------------------------------------------------------------------
def check_method(method: str) -> str:
    if method not in METHODS:
        raise ValueError(f"unknown rollout method {method!r}; expected one of {METHODS}")
    return method


def default_checkpoint(kind: str, checkpoints_dir=None) -> Path:
    """``data_samples/checkpoints/<kind>/checkpoint.pt`` (or the same under ``checkpoints_dir``)."""
    from ttlib import config

    root = Path(checkpoints_dir) if checkpoints_dir is not None else config.DATA_SAMPLES / "checkpoints"
    return root / kind / "checkpoint.pt"


def resolve_checkpoint(method: str, checkpoint=None, checkpoints_dir=None) -> Path | None:
    """The checkpoint a method loads (None for the expert); FileNotFoundError saying how to make it."""
    kind, name = POLICY_KIND.get(check_method(method)), checkpoint_name(method)
    if kind is None:
        return None
    path = Path(checkpoint) if checkpoint is not None else default_checkpoint(name, checkpoints_dir)
    if not path.is_file():
        raise FileNotFoundError(
            f"method {method!r} needs a trained {kind} policy, but there is no checkpoint at {path}. "
            f"Make it with `python -m ttlib reproduce --stages {TRAIN_STAGE[name]}`, or pass the "
            f"checkpoint of your own train_policy({kind!r}, ..., run_dir=DIR) run (DIR/checkpoint.pt)")
    return path


def make_runner(method: str, checkpoint=None, *, plan_fn: Callable | None = None,
                plan_prompt: str = "deictic_prompt", checkpoints_dir=None, device: str = "cpu",
                planner: VideoPlanner | None = None, yaw_control: str | None = None):
    """A policy runner by method name (see the module docstring), its checkpoint loaded once.

    ``checkpoint``: a path (default ``data_samples/checkpoints/<kind>/checkpoint.pt``). A checkpoint
    of another kind of policy is refused. ``diva-plan`` needs ``plan_fn``; ``plan_prompt`` names the
    :class:`EpisodeInfo` prompt it is given (``"deictic_prompt"`` or ``"prompt"``). A video method
    plans with ``planner`` (default: a :class:`VideoPlanner` of its model under ``checkpoints_dir``).
    ``yaw_control`` ("head" / "chunk") overrides the one the profile chose (:func:`chosen_yaw_control`).
    """
    check_method(method)
    if yaw_control is not None and yaw_control not in ("head", "chunk"):
        raise ValueError(f"yaw_control is 'head' or 'chunk', got {yaw_control!r}")
    if method == "expert":
        if yaw_control is not None:
            raise ValueError("the expert has no policy, so no yaw control: leave yaw_control out")
        return ExpertRunner()
    if planner is not None and method not in VIDEO_MODEL:
        raise ValueError(f"a planner is for the video methods {tuple(VIDEO_MODEL)}, not {method!r}")
    if method == "diva-plan" and plan_fn is None:
        raise ValueError("method 'diva-plan' needs plan_fn(first_frame, prompt, gesture) -> frames")
    if plan_fn is not None and method != "diva-plan":
        raise ValueError(f"plan_fn is for method 'diva-plan', not {method!r}")
    if plan_prompt not in ("deictic_prompt", "prompt"):
        raise ValueError(f"plan_prompt is 'deictic_prompt' or 'prompt', got {plan_prompt!r}")
    from ttlib.policy import load_policy

    path = resolve_checkpoint(method, checkpoint, checkpoints_dir)
    model = load_policy(path)
    kind = POLICY_KIND[method]
    if model.config.kind != kind:
        raise ValueError(f"{path} holds a {model.config.kind} policy; method {method!r} needs {kind}")
    if method in VIDEO_MODEL:
        planner = planner or VideoPlanner(VIDEO_MODEL[method], checkpoints_dir)
        if planner.name != VIDEO_MODEL[method]:
            raise ValueError(f"method {method!r} plans with {VIDEO_MODEL[method]}, not {planner.name}")
        runner = VideoPlanRunner(model, method, planner, device)
    elif kind == "diva":
        runner = DiVARunner(model, method, plan_fn, plan_prompt, device)
    else:
        runner = ACTRunner(model, method, device)
    chosen = yaw_control or chosen_yaw_control(method, kind)
    if chosen is not None:
        runner.yaw_control = chosen
    return runner


def chosen_yaw_control(method: str, kind: str | None = None) -> str | None:
    """The yaw control ("head" or "chunk") the profile's ``policy.yaw_control`` names for a method
    (e.g. "video-vlg": DiVA on one planner's plans) or else for its policy kind (e.g. "act_v"),
    chosen on validation seeds; None: the checkpoint's own."""
    from ttlib import config

    chosen = config.profile_dict()["policy"].get("yaw_control") or {}
    return chosen.get(method) or (chosen.get(kind) if kind else None)


# -- one episode ----------------------------------------------------------------------------------
def make_world():
    """A simulator with the active profile's camera size and control / physics rates."""
    from ttlib import config
    from ttlib.sim.world import World

    sim = config.profile().sim
    return World(image_hw=tuple(sim.image_hw), control_hz=sim.control_hz, physics_hz=sim.physics_hz)


def episode_info(world, scene, task, seed: int, demo: str | None) -> EpisodeInfo:
    """The test scene's prompts and goal, plus the expert's demonstration when the method needs it
    (run first, on the same scene; ``demo="gesture"`` skips filming it)."""
    from ttlib.eval.alignment import intent_from_task
    from ttlib.sim.tasks import deictic_prompt, goal_position, regular_prompt

    cam = world.camera
    info = EpisodeInfo(seed=int(seed), ood=bool(scene.ood), prompt=regular_prompt(scene, task, cam),
                       deictic_prompt=deictic_prompt(task), goal=goal_position(scene, task, cam),
                       camera=cam, intent=intent_from_task(scene, task, cam))
    if demo is not None:
        from ttlib.sim.demo import run_expert_episode

        info.demo, info.demo_failure = run_expert_episode(world, seed, scene=scene, task=task,
                                                          render=demo == "frames")
    return info


def check_chunk(chunk) -> tuple[np.ndarray, str | None]:
    """The chunk as (k, 7) float, and None, or why it cannot be executed (not finite).

    A wrong shape is a bug in the runner (ValueError); a NaN or inf is a policy failing, which
    ends the episode as a failure instead of crashing the run.
    """
    a = np.asarray(chunk, dtype=np.float64)
    if a.ndim == 1:
        a = a[None]
    if a.ndim != 2 or a.shape[1] != 7 or a.shape[0] < 1:
        raise ValueError(f"a runner returns a (k, 7) action chunk, got shape {np.shape(chunk)}")
    bad = ~np.isfinite(a)
    if bad.any():
        rows = sorted(set(np.nonzero(bad)[0].tolist()))
        return a, f"non-finite action values in chunk rows {rows} (of {len(a)})"
    return a, None


class SuccessWatch:
    """Follows the picked block's trajectory step by step and says when the episode should stop."""

    def __init__(self, start_xyz, goal, kind: str, stop_after: int = STOP_AFTER_SUCCESS):
        self.traj = [np.asarray(start_xyz, float)]
        self.goal, self.kind, self.stop_after = goal, kind, stop_after
        self.first_success: int | None = None       # steps executed when success first held

    def add(self, xyz) -> None:
        from ttlib.sim import metrics

        self.traj.append(np.asarray(xyz, float))
        if self.first_success is None and metrics.success(np.asarray(self.traj), self.goal,
                                                          self.kind)["success"]:
            self.first_success = len(self.traj) - 1

    @property
    def done(self) -> bool:
        return self.first_success is not None and len(self.traj) - 1 >= self.first_success + self.stop_after

    def scores(self) -> dict:
        from ttlib.sim import metrics

        return metrics.success(np.asarray(self.traj), self.goal, self.kind)


def rollout_episode(runner, seed: int, ood: bool | None = None, max_steps: int = MAX_STEPS,
                    record_video: bool = False, world=None,
                    stop_after_success: int = STOP_AFTER_SUCCESS) -> dict:
    """Run one test scene with a policy runner and score it with the paper's rules.

    ``ood=None``: OOD iff the seed lies in the ood_test range (as when recording). Returns
    ``{seed, ood, pick, place, success, steps, reason, first_success, ...}``, where ``place`` is the
    place rule alone and ``success`` is pick and place; ``closest_approach_m`` and ``other_lift_m``
    feed :func:`ttlib.eval.failures.failure_mode`; ``trajectory`` is the picked block's
    (steps + 1, 3) path; ``frames`` (steps + 1, H, W, 3) when ``record_video``. A chunk that is not
    finite, or a :class:`RolloutFailure` from the runner, ends the episode as a failure with the
    reason, never an exception; so does a simulator error (``sim_crash`` True: the world it ran in
    must be rebuilt). An imagined plan adds ``plan_aligned`` (the judge's verdict against the
    scene's own task), ``plan_reason`` and ``plan_seconds`` (None for methods without one), and
    ``plan`` (its frames) when ``record_video``; ``policy_seconds`` never includes the plan;
    ``yaw_control`` the policy's ("head" / "chunk"; None for the expert).
    """
    import pybullet

    from ttlib import config
    from ttlib.sim.tasks import sample_episode_spec

    if max_steps < 1:
        raise ValueError(f"max_steps must be at least 1, got {max_steps}")
    own_world = world is None
    world = world or make_world()
    t0 = time.perf_counter()
    steps, t_demo, policy_s, plan, scene_ood = 0, 0.0, 0.0, None, ood
    closest, other_lift = float("inf"), 0.0          # kept up to a crash, for ttlib.eval.failures
    try:
        scene, task = sample_episode_spec(seed, ood, world.camera)
        scene_ood = bool(scene.ood)
        config.seed_everything(int(seed))          # any randomness in a plan repeats per seed
        t1 = time.perf_counter()
        info = episode_info(world, scene, task, seed, getattr(runner, "demo", None))
        t_demo = time.perf_counter() - t1
        world.reset(scene)
        obs = world.observation(render=True)
        frames = [obs["frame"]] if record_video else None
        watch = SuccessWatch(obs["block_poses"][task.pick, :3], info.goal, task.kind, stop_after_success)
        start_z = np.asarray(obs["block_poses"])[:, 2].copy()
        others = [i for i in range(len(start_z)) if i != task.pick]
        closest = float(np.linalg.norm(obs["ee_pose"][:2] - obs["block_poses"][task.pick, :2]))
        other_lift = 0.0                            # for ttlib.eval.failures: why an episode failed
        reason = None
        want_frames = bool(getattr(runner, "needs_frames", True))
        try:
            runner.reset(scene, task, obs["frame"], info)
        except RolloutFailure as e:
            reason = str(e)
        plan = getattr(runner, "plan_record", None) if reason is None else None
        to_world = getattr(runner, "step_action", None)     # a policy's own action frame, per step
        while reason is None and steps < max_steps and not watch.done:
            q0 = time.perf_counter()
            try:
                chunk, bad = check_chunk(runner.act(obs))
            except RolloutFailure as e:
                chunk, bad = None, str(e)
            policy_s += time.perf_counter() - q0
            if bad:
                reason = f"policy failed at step {steps}: {bad}"
                log.warning("seed %s: %s", seed, reason)
                break
            for action in chunk:
                world.step(action if to_world is None else to_world(action, world.ee_pose()))
                steps += 1
                poses = world.block_poses()
                watch.add(poses[task.pick, :3])
                closest = min(closest, float(np.linalg.norm(world.ee_pose()[:2] - poses[task.pick, :2])))
                if others:
                    other_lift = max(other_lift, float((poses[others, 2] - start_z[others]).max()))
                if record_video:
                    frames.append(world.render())
                if steps >= max_steps or watch.done:
                    break
            obs = world.observation(render=want_frames)
        score = watch.scores()
        if reason is None:
            reason = (f"succeeded at step {watch.first_success}" if score["success"]
                      else f"no success within {max_steps} steps")
        out = {"seed": int(seed), "ood": bool(scene.ood), "method": getattr(runner, "name", None),
               "pick": bool(score["pick"]), "place": bool(score["place"]),
               "success": bool(score["success"]), "steps": steps, "reason": reason,
               "first_success": watch.first_success, "relation": task.relation,
               "prompt": info.prompt, "demo_failure": info.demo_failure,
               "trajectory": np.asarray(watch.traj, np.float32),
               "closest_approach_m": closest, "other_lift_m": other_lift,
               "seconds": time.perf_counter() - t0, "demo_seconds": t_demo, "policy_seconds": policy_s,
               "sim_crash": False, "yaw_control": getattr(runner, "yaw_control", None),
               **_plan_fields(plan, record_video)}
        if record_video:
            out["frames"] = np.asarray(frames, dtype=np.uint8)
        return out
    except pybullet.error as e:
        reason = f"simulator crashed at step {steps}: {type(e).__name__}: {e}"
        log.warning("seed %s: %s", seed, reason)
        return {"seed": int(seed), "ood": scene_ood,
                "method": getattr(runner, "name", None), "pick": False, "place": False,
                "success": False, "steps": steps, "reason": reason, "first_success": None,
                "relation": None, "prompt": None, "demo_failure": None,
                "trajectory": np.zeros((0, 3), np.float32), "closest_approach_m": closest,
                "other_lift_m": other_lift, "seconds": time.perf_counter() - t0, "demo_seconds": t_demo,
                "policy_seconds": policy_s, "sim_crash": True,
                "yaw_control": getattr(runner, "yaw_control", None), **_plan_fields(plan, record_video),
                **({"frames": np.zeros((0, world.camera.height, world.camera.width, 3), np.uint8)}
                   if record_video else {})}
    finally:
        if own_world:
            world.close()


def _plan_fields(plan: dict | None, with_frames: bool) -> dict:
    """An episode's plan entries (None where the method imagines no plan)."""
    plan = plan or {}
    out = {k: plan.get(k) for k in ("plan_aligned", "plan_reason", "plan_seconds")}
    out.update({k: v for k, v in plan.items() if k not in out and k != "plan_frames"})
    if with_frames and plan.get("plan_frames") is not None:
        out["plan"] = np.asarray(plan["plan_frames"], np.uint8)
    return out


# -- many episodes, in parallel --------------------------------------------------------------------
def write_video(frames, stem, fmt: str = "gif", fps: float = 10) -> list[str]:
    """Write an episode's frames as ``stem.gif`` and / or ``stem.npy``; returns the paths."""
    from ttlib.widgets.video import gif_bytes

    if fmt not in ("gif", "npy", "both"):
        raise ValueError(f"video format is 'gif', 'npy' or 'both', got {fmt!r}")
    stem = Path(stem)
    stem.parent.mkdir(parents=True, exist_ok=True)
    paths = []
    if fmt in ("gif", "both"):
        stem.with_suffix(".gif").write_bytes(gif_bytes(frames, fps=fps))
        paths.append(str(stem.with_suffix(".gif")))
    if fmt in ("npy", "both"):
        np.save(stem.with_suffix(".npy"), np.asarray(frames, np.uint8), allow_pickle=False)
        paths.append(str(stem.with_suffix(".npy")))
    return paths


class EpisodeWorker:
    """One simulator and one runner, reused episode after episode (in a worker process or here)."""

    def __init__(self, spec: dict, runner=None):
        self.spec = spec
        self.runner = runner or make_runner(spec["method"], spec["checkpoint"], plan_fn=spec["plan_fn"],
                                            plan_prompt=spec["plan_prompt"], planner=spec.get("planner"),
                                            yaw_control=spec.get("yaw_control"))
        self.world = make_world()
        warm_up = getattr(self.runner, "warm_up", None)
        if warm_up is not None:
            warm_up()

    def run(self, job: tuple) -> dict:
        seed, ood = job
        s = self.spec
        record = s["video_dir"] is not None or s["keep_frames"]
        res = rollout_episode(self.runner, seed, ood, s["max_steps"], record, self.world,
                              s["stop_after_success"])
        if res["sim_crash"]:                 # the physics server is gone: the next episode gets a new one
            self.world.close()
            self.world = make_world()
        if s["video_dir"] is not None:
            tag = "ood" if res["ood"] else "in"
            stem = Path(s["video_dir"]) / f"{s['method']}_{seed}_{tag}"
            res["video"] = write_video(res["frames"], stem, s["video_format"], s["video_fps"]) \
                if len(res["frames"]) else []
            if res.get("plan") is not None:       # the imagined plan beside the rollout
                res["plan_video"] = write_video(res["plan"], stem.with_name(stem.name + "_plan"),
                                                s["video_format"], s["video_fps"])
            if not s["keep_frames"]:
                del res["frames"]
                res.pop("plan", None)
        return res

    def close(self) -> None:
        self.world.close()


_WORKER: EpisodeWorker | None = None


def _init_worker(spec: dict) -> None:
    """Pool initializer: one thread for torch (the cores belong to the pool), one worker each."""
    global _WORKER
    import torch

    torch.set_num_threads(1)
    _WORKER = EpisodeWorker(spec)


def _run_job(job: tuple) -> tuple[int, dict]:
    i, seed, ood = job
    return i, _WORKER.run((seed, ood))


def _ood_flags(seeds: list, ood) -> list:
    """One OOD flag per seed: a single bool / None for all, or a sequence as long as the seeds."""
    if ood is None or isinstance(ood, (bool, np.bool_)):
        return [None if ood is None else bool(ood)] * len(seeds)
    flags = list(ood)
    if len(flags) != len(seeds):
        raise ValueError(f"ood has {len(flags)} flags for {len(seeds)} seeds")
    return [None if f is None else bool(f) for f in flags]


def run_rollouts(method: str, seeds, ood=None, workers: int = 2, checkpoint=None,
                 video_dir=None, progress: bool = True, *, max_steps: int | None = None,
                 plan_fn: Callable | None = None, plan_prompt: str = "deictic_prompt",
                 keep_frames: bool = False, video_format: str = "gif", checkpoints_dir=None,
                 planner: VideoPlanner | None = None, yaw_control: str | None = None) -> list[dict]:
    """Roll out ``method`` on each seed; returns one :func:`rollout_episode` dict per seed, in order.

    ``ood``: True / False / None (by seed range) for all seeds, or one flag per seed (so in- and
    out-of-distribution scenes share one pool). ``workers > 1``: spawned worker processes, each
    with its own simulator, one torch thread, and the checkpoint loaded once; a ``plan_fn`` must
    then be a module-level function (it is pickled). ``video_dir``: each episode's video is written
    there (``<method>_<seed>_<in|ood>.gif``, a video method's plan beside it as ``..._plan.gif``);
    ``keep_frames`` returns the frames (and plans) too. A video method's models come from
    ``checkpoints_dir`` (default data_samples/checkpoints) unless ``planner`` is given; each worker
    loads them once. ``yaw_control`` overrides the profile's choice for the policy (see
    :func:`make_runner`). Everything is checked here first (method, checkpoints, plan_fn) so bad input
    fails at once.
    """
    import multiprocessing as mp

    from tqdm.auto import tqdm

    from ttlib import config

    seeds = [int(s) for s in seeds]
    flags = _ood_flags(seeds, ood)
    if workers < 1:
        raise ValueError(f"workers must be at least 1, got {workers}")
    roll = config.profile().rollout
    if planner is None and check_method(method) in VIDEO_MODEL:
        planner = VideoPlanner(VIDEO_MODEL[method], checkpoints_dir)   # paths checked here, models lazily
    spec = {"method": check_method(method), "checkpoint": resolve_checkpoint(method, checkpoint),
            "plan_fn": plan_fn, "plan_prompt": plan_prompt, "planner": planner,
            "max_steps": int(max_steps or roll.max_steps), "stop_after_success": roll.stop_after_success,
            "video_dir": None if video_dir is None else str(video_dir), "keep_frames": bool(keep_frames),
            "video_format": video_format, "video_fps": roll.video_fps, "yaw_control": yaw_control}
    runner = make_runner(method, spec["checkpoint"], plan_fn=plan_fn, plan_prompt=plan_prompt,
                         planner=planner, yaw_control=yaw_control)
    jobs = [(i, s, f) for i, (s, f) in enumerate(zip(seeds, flags))]
    workers = min(int(workers), max(1, len(jobs)))
    results: list = [None] * len(jobs)
    bar = tqdm(total=len(jobs), desc=f"rollouts {method}", unit="ep", disable=not progress)

    def collect(i, res):
        results[i] = res
        bar.update(1)
        done = [r for r in results if r is not None]
        bar.set_postfix(success=f"{sum(r['success'] for r in done)}/{len(done)}")

    try:
        if workers == 1:
            worker = EpisodeWorker(spec, runner)
            try:
                for i, s, f in jobs:
                    collect(i, worker.run((s, f)))
            finally:
                worker.close()
        else:
            del runner                              # validated; each worker loads its own
            _check_picklable(plan_fn)
            with mp.get_context("spawn").Pool(workers, _init_worker, (spec,)) as pool:
                for i, res in pool.imap_unordered(_run_job, jobs):
                    collect(i, res)
    finally:
        bar.close()
    return results


def _check_picklable(plan_fn) -> None:
    if plan_fn is None:
        return
    try:
        pickle.dumps(plan_fn)
    except (pickle.PicklingError, TypeError, AttributeError) as e:
        raise ValueError(f"plan_fn cannot be sent to worker processes ({e}): make it a module-level "
                         f"function, or run with workers=1") from None


def summarize(results: list[dict]) -> dict:
    """Pick and overall place (pick and place) rates of a list of episodes, as the paper's table."""
    n = len(results)
    return {"pick": sum(r["pick"] for r in results) / max(n, 1),
            "place": sum(r["success"] for r in results) / max(n, 1), "episodes": n}
