"""Profiles, paths, seed ranges and seeding: the one place every size of the course is named.

A learner gets the ``laptop`` profile by default. ``TT_PROFILE=ci`` keeps every notebook to a couple
of minutes (it still trains every model for real, briefly); ``TT_PROFILE=gpu`` moves to CUDA with
bigger configurations.

Each stage of the course owns one section of a profile (``sim``, ``edm``, ``vdm``, ``policy``,
``rollout``...). ``profile().sim.image_hw`` reads one size; ``profile("ci")`` asks for a named one.
"""
from __future__ import annotations

import os
import random
from pathlib import Path
from types import SimpleNamespace

import numpy as np

REPO_ROOT = Path(__file__).resolve().parent.parent
DATA_SAMPLES = REPO_ROOT / "data_samples"
RUNS = Path(os.environ.get("TT_RUNS", REPO_ROOT / "runs"))  # scratch space, never committed

# ---------------------------------------------------------------------------------------------
# Seeds. A scene is built from one integer seed. The ranges are disjoint, so a test scene can never
# be a training scene: every seed at or above TRAIN_SEED_LIMIT is never trained on.
TRAIN_SEED_LIMIT = 1_000_000
SEED_RANGES = {
    "train": (0, TRAIN_SEED_LIMIT),            # in-distribution demonstrations for training
    "val": (1_000_000, 1_100_000),             # in-distribution, held out for model selection
    "test": (2_000_000, 3_000_000),            # in-distribution, held out for every reported figure
    "ood_test": (3_000_000, 4_000_000),        # out-of-distribution scenes (four identical blocks)
}


def repo_relative(value):
    """A path (or path string) inside the repository written from its root, e.g.
    "data_samples/checkpoints/vdm_VL/checkpoint.pt", so that logs and provenance read the same on
    every machine; anything else is returned as it was."""
    root = str(REPO_ROOT) + "/"
    if isinstance(value, Path):
        value = str(value)
    return value[len(root):] if isinstance(value, str) and value.startswith(root) else value


def seed_range(name: str) -> tuple[int, int]:
    """The half-open range [start, stop) of seeds of a named split."""
    if name not in SEED_RANGES:
        raise ValueError(f"unknown seed range {name!r}; expected one of {sorted(SEED_RANGES)}")
    return SEED_RANGES[name]


def split_of_seed(seed: int) -> str:
    """Which named split a seed belongs to (ValueError if none)."""
    for name, (lo, hi) in SEED_RANGES.items():
        if lo <= seed < hi:
            return name
    raise ValueError(f"seed {seed} is in no named range {SEED_RANGES}")


def parse_seeds(text: str, within: str | None = None) -> range:
    """Parse ``"A:B"`` (half-open) into a range, e.g. ``"2000000:2000100"``; with ``within`` (a
    named split, e.g. ``"val"``) the range must lie inside that split."""
    try:
        a, b = (int(x) for x in text.split(":"))
    except ValueError:
        raise ValueError(f"--seeds must look like A:B with integers, got {text!r}") from None
    if b <= a:
        raise ValueError(f"--seeds {text!r}: B must be greater than A")
    if within is not None:
        lo, hi = seed_range(within)
        if a < lo or b > hi:
            raise ValueError(f"--seeds must lie in the {within} range {lo}:{hi}, got {text}")
    return range(a, b)


def seed_everything(seed: int) -> None:
    """Seed Python, NumPy and PyTorch (CPU and CUDA) so a run repeats exactly."""
    random.seed(seed)
    np.random.seed(seed % 2**32)
    try:
        import torch

        torch.manual_seed(seed)
        if torch.cuda.is_available():
            torch.cuda.manual_seed_all(seed)
    except ImportError:  # the simulator alone does not need torch
        pass


# The laptop profile's V+L+G recipe (vdm.gesture.phases), each phase from the last one's weights;
# "deictic" is the share of 8 validation scenes whose plan, with "put this to there" and the
# recorded gesture, moved the gestured block to its goal (notes/LOG.md; one core each, bf16).
# 1-3. The paper's stage 2, the UNet frozen: 1,000 + 1,500 + 2,000 steps (2,101 s, 1,140 s, 1,250 s).
#    The plans take the gestured block but draw nothing of its colour at the goal: 1 of 16 deictic
#    (V+L alone: 1 of 16); with the regular prompt 16 of 16, as V+L.
# 4. The UNet's own copy trains beside the branch (``tune_unet``), the locator's losses read
#    through it, more deictic clips; the first half of a 4,000-step cosine (2,084 s). A block now
#    reaches the goal, of the wrong colour: 2 of 8 (at 4,000 steps still 2 of 8).
# 5. The pointer (ttlib.vdm.pointer): the look of the block under "this" added to the words,
#    2,500 steps (2,650 s): 7 of 8 at 1,750 steps.
_GESTURE_TUNED = {"tune_unet": True, "lr": 1e-4, "deictic_p": 0.7, "locator_weight": 1.0,
                  "track_weight": 1.0, "locator_clips": 1, "ckpt_every": 250}
_GESTURE_PHASES = ({}, {"steps": 1500}, {"steps": 2000},
                   {**_GESTURE_TUNED, "steps": 2000, "schedule_steps": 4000},
                   {**_GESTURE_TUNED, "steps": 2500, "pointer": True})
# V+G: the V UNet has no locator head and no words for the pointer to join, so no locator losses.
# 1. The ablations' budget (ttlib.vdm.ablations): a fresh branch, the tuned UNet and the pointer,
#    800 steps: 1 of 16 test plans aligned. The V UNet, never told the task, must learn all of it
#    from the gesture, where V+L+G's branch had 9,000 steps beside a UNet that knew the words.
# 2. 3,200 more steps from there, the same settings (4,000 in all, 71 minutes on one core):
#    11 of 16 validation plans aligned (1 after the first phase); 0.69 / 0.44 on the test scenes.
# 3. 3,200 more again (7,200 in all, 1.92 h on one core), as the loss was still falling (mean of
#    the last 100 steps 0.545 -> 0.492): 13 of 16 validation plans aligned; 0.75 / 0.50 on the test scenes.
_GESTURE_V = {**_GESTURE_TUNED, "locator_weight": 0.0, "track_weight": 0.0, "pointer": True}
_GESTURE_V_PHASES = ({**_GESTURE_V, "steps": 800}, {**_GESTURE_V, "steps": 3200}, {**_GESTURE_V, "steps": 3200})

# The laptop DiVA's three legs from scratch (the profile's ``policy.scratch``, explained there),
# also the ACT baselines' recipe and the DiVA ablations' budget.
_DIVA_SCRATCH_LEGS = tuple(
    {"steps": steps, "batch_size": 32, "samples_per_plan": 8, "start_samples": (2, 4),
     "lr": lr, "schedule": "cosine", "warmup_steps": warmup,
     "action_weights": (1, 1, 1, 1, 1, 0, 1), "l2_weights": (0, 0, 0, 0, 0, 0.3, 0),
     "grasp_yaw_weight": head, "data": ("train", "train_more", "perturbed", "perturbed_turn"),
     "model": {"action_frame": "start", "grasp_yaw_head": True, "yaw_control": "head"}}
    for steps, lr, warmup, head in ((5000, 3e-4, 200, 1.0), (1500, 2e-4, 50, 0.3), (2000, 2e-4, 50, 0.3)))

# ---------------------------------------------------------------------------------------------
# Profiles. Every stage adds its own section; the three profiles share the same keys.
# The laptop profile's V+L recipe after stage1_long (vdm.stage1_locate): 19 legs in five phases, each
# leg from the last one's weights. "Aligned" is tools/plan_quality.py's verdict (the plan moves the
# named block to its goal); each phase stayed because it aligned more plans than the one before.
# One leg: the locator head (ttlib.vdm.locator) points at the named block and its goal from 2 extra
# clips a step at sigma 20-80, on the demonstrations and a second task on each of their scenes;
# 2,000 steps at half stage1_long's peak rate, the locator clips counting in the diffusion loss too.
_LOCATE_LEG = {"steps": 2000, "lr": 1e-4, "warmup_steps": 100, "ema_decay": 0.999, "schedule": "cosine",
               "ckpt_every": 250, "locator_weight": 0.2, "locator_clips": 2, "locator_diffuse": True,
               "data": ("train", "train_second"), "modes": ("VL",)}
# 1. Base locator, 6 legs (the first without the locator clips in the diffusion loss): prompt
#    grounding (tools/prompt_grounding.py) 0.22 -> 0.69; aligned on 16 test scenes 0.12 -> 0.25.
_LOCATE_BASE = ({**_LOCATE_LEG, "steps": 2500, "locator_diffuse": False}, *(_LOCATE_LEG,) * 5)
# 2. Loss weights, 5 legs: motion (aligned 0.31); block weights on every block (ttlib.vdm.model.
#    block_weights) 8 then 16 (0.50, 0.50; motion alone 0.38); end weights (the last frame 1 + s times
#    the first, ttlib.vdm.model.end_weights) s = 3 then 6 (0.56, 0.56; SSIM 0.737 -> 0.743).
_MOTION = {"motion_weight": 4.0}
_BLOCK = {**_MOTION, "block_weight": 16.0, "block_weight_all": True}
_LOCATE_WEIGHTS = ({**_LOCATE_LEG, **_MOTION},
                   {**_LOCATE_LEG, **_MOTION, "block_weight": 8.0, "block_weight_all": True},
                   {**_LOCATE_LEG, **_BLOCK},
                   {**_LOCATE_LEG, **_BLOCK, "end_weight": 3.0},
                   {**_LOCATE_LEG, **_BLOCK, "end_weight": 6.0})
# 3. The stronger locator on wider data, 3 legs: locator weight 1.0 (aligned 0.41 against 0.38 on 32
#    validation scenes), then, against a generalisation gap (0.75 of its own training scenes, 0.41
#    of validation), 1,900 and 2,900 scenes instead of 400: 0.56 and 0.69.
_LOCATE_LEG_STRONG = {**_LOCATE_LEG, "locator_weight": 1.0, **_BLOCK, "end_weight": 6.0}
_WIDER_DATA = ("train", "train_second", "train_more", "train_extra", "train_more_second")
_LOCATE_STRONG = ({**_LOCATE_LEG_STRONG, "steps": 1200},
                  {**_LOCATE_LEG_STRONG, "steps": 2400, "data": _WIDER_DATA},
                  {**_LOCATE_LEG_STRONG, "steps": 2400, "data": (*_WIDER_DATA, "train_wide")})
# 4. Faint blocks, 3 legs on 4,900 scenes: grey, the colour nearest the table in latent space
#    (ttlib.vdm.model.block_contrasts), aligned 0 of 11 against 44 of 53. Each block weighed by
#    how faint it is (ttlib.vdm.model.contrast_emphasis) and faint named blocks drawn more often
#    (ClipDataset.faint_pick_weights: grey 41 % of the clips): 54 of 64 (grey 8 of 11) against 44;
#    then 50 against 47 and 58 against 53, each on 64 fresh validation scenes.
_FAINT = {"block_contrast": True, "faint_oversample": 2.0}
_LOCATE_FAINT = ({**_LOCATE_LEG_STRONG, "steps": 2400, **_FAINT,
                  "data": (*_WIDER_DATA, "train_wide", "train_wide_second", "train_vast")},) * 3
# 5. Colour twins, 2 legs: when the named block shares its colour with a block of the other shape
#    the plans aligned 0.57 against 0.95. 1,000 twin tasks and their scenes' demonstrations, twin
#    clips drawn twice: 81 against 71 aligned on 64 fresh validation + 32 twin-only scenes; 1,000
#    more, drawn once (about the same share of the draws, 0.58): 87 against 76.
_LOCATE_TWINS = ({**_LOCATE_LEG_STRONG, "steps": 2400, **_FAINT, "twin_oversample": 2.0,
                  "data": (*_WIDER_DATA, "train_wide", "train_twin", "train_twin_pair")},
                 {**_LOCATE_LEG_STRONG, "steps": 2400, **_FAINT,
                  "data": (*_WIDER_DATA, "train_wide", "train_twin", "train_twin_pair", "train_twin_second",
                           "train_twin_second_pair")})
_LOCATE_RECIPE = (*_LOCATE_BASE, *_LOCATE_WEIGHTS, *_LOCATE_STRONG, *_LOCATE_FAINT, *_LOCATE_TWINS)

_PROFILES: dict[str, dict] = {
    "ci": {
        "device": "cpu",
        "sim": {"image_hw": (64, 96), "control_hz": 10, "physics_hz": 240,
                "sample_episodes": 8, "bench_episodes": 10, "workers": 2},
        "edm": {  # notebook 01 and `bench edm` (sizes only; the method is in ttlib.diffusion)
            "toy_hidden": 64, "toy_depth": 3, "toy_steps": 600, "toy_batch": 256,
            "toy_lr": 3e-3, "toy_eval_samples": 4000, "step_counts": (4, 8, 18, 35),
            "noise_demo_steps": 400,
            "image_hw": (16, 24), "image_channels": (16, 32), "image_episodes": 8, "image_every": 2,
            "image_steps": 200, "image_batch": 16, "image_lr": 2e-3, "image_sample_steps": 12,
            "image_grid": 8, "image_threads": 1,   # 1: CI shares its cores; 0: all this machine has
            "bench_samples": 20_000, "bench_train_steps": 500,
        },
        "vdm": {   # video model (notebooks 02-04): sizes chosen for fp32 on 2 CPU cores
            "frames": 8, "latent_hw": (16, 24), "text_len": 24, "mode": "VL", "target": "latents",
            "autoencoder": {"channels": (16, 32), "encoder_blocks": 1, "decoder_blocks": 1,
                            "steps": 40, "batch_size": 8, "lr": 2e-3,
                            "decoder_finetune": {"steps": 20, "batch_size": 8, "lr": 5e-4,
                                                 "loss": "mse", "latent_noise": 0.1}},
            "unet": {"channels": (16, 32, 32), "layers_per_block": 1,
                     "attention": (False, True, True), "head_dim": 16},
            "image_encoder_width": (16, 32, 64),
            "stage0": {"steps": 20, "batch_size": 2, "lr": 1e-3},
            "stage1": {"steps": 20, "batch_size": 2, "lr": 5e-4},
            "sampler": {"steps": 8, "guidance": (1.0, 3.0), "keep_still": {"kappa": 0.6, "tau": 0.1}},
            "fps": 7, "motion_bucket_id": 200, "noise_aug_strength": 0.1, "cond_dropout": 0.1,
            "feature_net": {"steps": 30, "batch_size": 8},
            # the gesture ControlNet (ttlib.vdm.controlnet, notebook 03): a few real steps
            "gesture": {"steps": 6, "batch_size": 2, "lr": 2e-4, "warmup_steps": 2, "ckpt_every": 3,
                        "deictic_p": 0.5, "latent_mask_p": 0.2, "data": ("train",),
                        "reduced": {**_GESTURE_TUNED, "steps": 4, "ckpt_every": 2, "pointer": True}},
            # the AVDC-like baseline (ttlib.vdm.pixel): a few real steps
            "avdc_like": {"steps": 4, "batch_size": 2, "lr": 1e-3, "warmup_steps": 1, "ckpt_every": 2},
            "bench_episodes": 2,
        },
        "policy": {  # DiVA and the ACT baselines (ttlib.policy): tiny, trains for real in seconds
            "chunk": 10, "num_goals": 4, "dim": 64, "resnet_width": 8, "tokens": 16,
            "enc_layers": 2, "dec_layers": 2, "heads": 4, "ffn": 128, "dropout": 0.0,
            "constant_action_std": 1e-3,   # roll / pitch left out of the loss (ttlib.policy.settings)
            "gripper_state": True,         # the fingers' opening with the pose (see the laptop profile)
            "steps": 60, "batch_size": 8, "lr": 1e-3, "weight_decay": 1e-4, "grad_clip": 1.0,
            # the DiVA ablations' one budget (ttlib.policy.ablations): a few real steps
            "ablation": {"steps": 4, "batch_size": 8, "samples_per_plan": 4, "lr": 1e-3, "ckpt_every": 2,
                         "data": ("train",)},
            # DiVA fine-tuned on imagined plans (ttlib.policy.plan_tuning): two real steps
            "plan_tuning": {"steps": 2, "batch_size": 8, "samples_per_plan": 4, "lr": 1e-3, "ckpt_every": 1,
                            "data": ("train",), "plan_data": ("train",), "plan_goal_p": 0.5},
        },
        "rollout": {  # closed-loop rollouts (ttlib.eval.rollout, `bench rollouts`); the paper's rules
            "max_steps": 250, "stop_after_success": 5, "workers": 2,
            "bench_episodes": 2,   # a smoke run: 2 scenes per test set
            "video_fps": 10,
        },
        "labeling": {  # automatic gesture labels (ttlib.labeling, notebook 04, `bench labeling`)
            "notebook_steps": 150,   # notebook 04's own detector: shows the loop in ~20 s
            "bench_episodes": 10,    # per test set (in distribution, OOD)
        },
    },
    "laptop": {
        "device": "cpu",
        "sim": {"image_hw": (64, 96), "control_hz": 10, "physics_hz": 240,
                "sample_episodes": 32, "bench_episodes": 200, "workers": 2},
        "edm": {
            "toy_hidden": 128, "toy_depth": 3, "toy_steps": 3000, "toy_batch": 512,
            "toy_lr": 2e-3, "toy_eval_samples": 20_000, "step_counts": (4, 8, 12, 18, 35, 64),
            "noise_demo_steps": 1500,
            "image_hw": (32, 48), "image_channels": (16, 32, 64), "image_episodes": 32,
            "image_every": 1, "image_steps": 600, "image_batch": 32, "image_lr": 1e-3,
            "image_sample_steps": 18, "image_grid": 16, "image_threads": 0,
            "bench_samples": 100_000, "bench_train_steps": 3000,
        },
        "vdm": {
            "frames": 8, "latent_hw": (16, 24), "text_len": 24, "mode": "VL", "target": "latents",
            "autoencoder": {"channels": (32, 64), "encoder_blocks": 1, "decoder_blocks": 2,
                            "steps": 1500, "batch_size": 16, "lr": 2e-3,
                            # then the decoder alone on MSE, the encoder frozen (stage train_vdm_decoder);
                            # latent noise 0.1: without it the plans decoded worse (notes/LOG.md)
                            "decoder_finetune": {"steps": 3000, "batch_size": 16, "lr": 5e-4,
                                                 "loss": "mse", "latent_noise": 0.1}},
            "unet": {"channels": (24, 48, 64), "layers_per_block": 1,   # ~2.0M, 17 GFLOP a step
                     "attention": (False, True, True), "head_dim": 16},
            "image_encoder_width": (32, 64, 128),
            # Sized for the 60-minute budget on 2 fp32 cores (~1.2 s a step): far fewer steps than a
            # good video model wants; the GPU profile trains 50x longer.
            "stage0": {"steps": 600, "batch_size": 4, "lr": 4e-4},
            "stage1": {"steps": 600, "batch_size": 4, "lr": 2e-4},
            # V+L then goes on for 10x longer (with an EMA of the weights): past the 60-minute
            # budget, because 600 steps do not yet beat copying the first frame (notes/LOG.md).
            # target "latents" (SVD's): the "residual" target, 600 + 3,000 steps, measured worse on
            # every figure than these 600 + 6,000 (results/vdm_residual.json).
            "stage1_long": {"steps": 6000, "lr": 2e-4, "warmup_steps": 100, "ema_decay": 0.999,
                            "modes": ("VL",)},
            # Then the locator recipe, 19 legs in five phases (_LOCATE_RECIPE above, each with its
            # measured reason): base locator, loss weights, stronger locator on wider data, faint
            # blocks, colour twins.
            "stage1_locate": _LOCATE_RECIPE,
            # guidance's unconditional branch drops the context and the first-frame latent (SVD's
            # rule): dropping the context alone grounds more (0.66) but aligns less
            # keep_still: the static-camera prior (ttlib.vdm.still): latent cells that changed less
            # than kappa show the first frame. 0.5 kept every aligned plan on 64 fresh validation
            # scenes and lifted SSIM 0.776 -> 0.796; 0.6 then beat it on 64 more (0.795 against
            # 0.793, 49 aligned against 48); 0.7 cost 3 plans of 24
            "sampler": {"steps": 25, "guidance": (1.0, 3.0), "guidance_drop": "all",
                        "keep_still": {"kappa": 0.6, "tau": 0.1}},
            "fps": 7, "motion_bucket_id": 200, "noise_aug_strength": 0.1, "cond_dropout": 0.1,
            "feature_net": {"steps": 1000, "batch_size": 16},
            # The gesture ControlNet (stage 2, ttlib.vdm.controlnet): the branch beside the V (V+G) or
            # V+L (V+L+G) UNet, on the demonstrations with their recorded gesture points, half of the
            # clips with the deictic prompt; the V+L model's loss weights (the same few latent cells
            # decide whether the right block moved). EMA 0.99: at 0.999 the average would still hold
            # 0.999^1000 = 37 % of the zero-initialised branch after the run.
            "gesture": {"steps": 1000, "batch_size": 4, "lr": 2e-4, "warmup_steps": 100,
                        "schedule": "cosine", "ema_decay": 0.99, "ckpt_every": 100,
                        "deictic_p": 0.5, "latent_mask_p": 0.2, "conv_in_init": "copy",
                        "motion_weight": 4.0, "block_weight": 16.0, "block_weight_all": True,
                        "end_weight": 6.0, "data": ("train",),
                        "phases": _GESTURE_PHASES, "phases_V": _GESTURE_V_PHASES,
                        # the ablations' and the automatic labels' one budget (ttlib.vdm.ablations):
                        # a fresh branch, the tuned UNet and the pointer from the first step, 800
                        # steps (about 27 minutes on one core)
                        "reduced": {**_GESTURE_TUNED, "steps": 800, "ckpt_every": 200, "pointer": True}},
            # The AVDC-like baseline (ttlib.vdm.pixel): the same UNet on the camera's frames averaged
            # to 16 x 24, V+L from scratch (AVDC has no pretraining), stage 0's rate. A budget of
            # about 2 hours on one core: 1.5-1.8 s a step (CPU seconds, one torch thread, bf16
            # autocast, batch 4), so 4,000 steps.
            "avdc_like": {"steps": 4000, "batch_size": 4, "lr": 4e-4, "warmup_steps": 100,
                          "schedule": "cosine", "ema_decay": 0.999, "ckpt_every": 250},
            "bench_episodes": 16,   # per test set: 4 plans a scene (stage 0, V, V+L regular and deictic); 8 could not rank close models
        },
        "policy": {  # paper's layout (4 + 7 layers, 16 tokens, k = 10) at width 128, from scratch
            "chunk": 10, "num_goals": 8, "dim": 128, "resnet_width": 16, "tokens": 16,
            "enc_layers": 4, "dec_layers": 7, "heads": 4, "ffn": 256, "dropout": 0.1,
            "constant_action_std": 1e-3,   # roll / pitch left out of the loss (ttlib.policy.settings)
            # the fingers' opening joins the pose input (as Bridge's state has the gripper): at 750
            # phase-1 steps the loss fell from 0.574 to 0.456, the gripper's held-out L1 from 0.65
            # to 0.29 (tools/gripper_probe.py)
            "gripper_state": True,
            # The hand's xyz move since the previous query joins it too, with 5 cm of Gaussian noise
            # in training only: clean, the policy copied its last move and looked at no
            # image (0 of 100 validation scenes); noised, the full recipe placed 75 of 100 against
            # the 27 of the DiVA shipped before it (notes/LOG.md).
            "velocity_state": True, "velocity_noise": 0.05,
            # Phase 1: 4 timesteps share each plan's goal frames (batch 16 = 4 plans x 4 steps).
            # Cut to 2,000 + 1,000 + 2,500 steps with the fingers' opening (40 minutes),
            # it placed 1 of 100 validation scenes (picked 5): the full recipe stays.
            "steps": 4000, "batch_size": 16, "samples_per_plan": 4, "lr": 3e-4, "weight_decay": 1e-4,
            "grad_clip": 1.0, "ckpt_every": 250,
            # Phase 2 (DiVA): from phase 1's weights, twice the batch (8 plans would cost 2x; 4 plans
            # x 8 steps cost 1.4x) and a cosine decay: the small last steps make actions precise.
            # Phase 1 alone ignores the frames for its first ~1,000 steps (shuffling a batch's
            # frames left the loss unchanged) and ends too imprecise to grasp (notes/LOG.md).
            "finetune": {"steps": 2000, "batch_size": 32, "samples_per_plan": 8, "lr": 3e-4,
                         "schedule": "cosine"},
            # Phase 3 (DiVA): from phase 2, the clean demonstrations plus as many perturbed ones
            # (executed with noise, labelled with the expert's clean actions: ttlib.sim.perturb).
            # Phases 1-2 alone follow a demo's path but cannot come back once a chunk ends ~1 cm off
            # it (notes/LOG.md).
            "recover": {"steps": 3500, "batch_size": 32, "samples_per_plan": 8, "lr": 2e-4,
                        "schedule": "cosine", "warmup_steps": 100, "data": ("train", "perturbed")},
            # Phase 4 (DiVA): from phase 3, the same settings on 900 clean + 900 perturbed
            # demonstrations (runs/data/train_more, perturbed_more: the paper trains on 900). On
            # validation scenes it placed 84 / 100 in distribution (phase 3: 83) and 85 / 100 OOD
            # (phase 3: 72). More steps on the same data did not help.
            "more": {"steps": 2500, "batch_size": 32, "samples_per_plan": 8, "lr": 2e-4,
                     "schedule": "cosine", "warmup_steps": 100,
                     "data": ("train", "train_more", "perturbed", "perturbed_more")},
            # Phase 5 (DiVA): from phase 4, 1,000 more clean and 1,000 more perturbed
            # demonstrations (runs/data/train_extra, perturbed_extra): 1,900 + 1,900 in all, and more
            # steps for the larger set. Validation: 91 / 100 placed in distribution, 91 / 100 OOD
            # (phase 4: 84 / 85); a sixth phase on 2,900 + 2,900 placed 90 / 89, so it stops here.
            "extra": {"steps": 4000, "batch_size": 32, "samples_per_plan": 8, "lr": 2e-4,
                      "schedule": "cosine", "warmup_steps": 100,
                      "data": ("train", "train_more", "train_extra", "perturbed", "perturbed_more",
                               "perturbed_extra")},
            # The shipped recipe: phases 1-5 above are replaced by one run from scratch in
            # three legs (each from the last's weights), kept above for the record. Translations in
            # the hand's start frame (ttlib.policy.action_frame); a grasp-yaw head
            # (PolicyConfig.grasp_yaw_head) whose prediction at the first query sets the turn
            # (yaw_control "head"); a squared error instead of L1 on the yaw; 2 of each plan's 8
            # timesteps from its first 4 steps; 900 clean + 600 perturbed + 2,000 delayed-turn demos.
            # Phase 5 never turned the gripper and lost the turned cubes; this places 94 / 99 of the
            # validation scenes (phase 5: 91 / 91; notebook 05, sections 7-8).
            "scratch": _DIVA_SCRATCH_LEGS,
            # The ACT baselines train with the shipped DiVA's recipe above (the same legs, data,
            # steps, batch and losses, the grasp-yaw head included): as many samples as DiVA, and
            # the settings that served DiVA best on validation seeds (reproduce: train_act_*).
            "act_recipe": "scratch",
            # Each row's yaw control, by method or policy kind (ttlib.eval.rollout.chosen_yaw_control),
            # chosen on validation seeds by place, then pick, a full tie keeping the trained "head".
            # ACT rows on 1001500:1001550 (in distribution): ACT-V "head" 0.04 / 0.00 pick / place,
            # "chunk" 0.06 / 0.00; ACT-V+L 0.04 / 0.02 with either; ACT-V+L+G "head" 0.66 / 0.50,
            # "chunk" 0.66 / 0.46.
            # Video rows on 1001700:1001740 in distribution and OOD, on the same plans (`bench
            # rollouts --seeds 1001700:1001740 --yaw-control ... --plan-cache runs/plans`): the
            # grasp-yaw head reads the cube's turn from the plan, and an imagined plan draws the
            # turned gripper poorly (median error 25 / 17 degrees, against 1 on oracle plans).
            # Place of 40 + 40: video-vlg "chunk" 33 + 28, "head" 24 + 31; video-vg "chunk" 23 + 21,
            # "head" 20 + 17; video-vl 29 + 9 with either, pick 30 + 12 with "chunk", 29 + 12 "head".
            # The video rows now act with DiVA tuned on imagined plans (ttlib.eval.rollout.
            # POLICY_CHECKPOINT), chosen again: video-vlg "head" 35 + 33, "chunk" 32 + 33; video-vg
            # "head" 33 + 29, "chunk" 29 + 27; video-vl "chunk" 36 + 10, "head" 36 + 9.
            "yaw_control": {"act_v": "chunk", "act_vl": "head", "act_vlg": "head", "video-vlg": "head",
                            "video-vg": "head", "video-vl": "chunk"},
            # The DiVA ablations' one budget (ttlib.policy.ablations: N goal frames, temporal noise):
            # the shipped DiVA's three legs, 8,500 steps. At half the first leg (2,500 steps) the
            # best variant (N = 8 with noise) placed 3 of 200 test scenes on V+L+G plans and 0 of 10
            # validation scenes on the expert's own video (results/rollouts_diva_ablations_half_leg.json):
            # the variants differed only in pick. 2,432-2,957 s a variant with three or four runs
            # on two cores, bf16 (results/reproduce_log.json).
            "ablation": tuple({**leg, "ckpt_every": 250} for leg in _DIVA_SCRATCH_LEGS),
            # DiVA fine-tuned on the V+L+G model's plans of the 400 scenes of runs/data/train
            # (ttlib.policy.plan_tuning): from the shipped DiVA, the last leg's settings at half its
            # rate, half of the drawn plans imagined, on the clean and the perturbed demonstrations.
            "plan_tuning": {**_DIVA_SCRATCH_LEGS[2], "steps": 1500, "lr": 1e-4, "ckpt_every": 250,
                            "data": ("train", "perturbed"), "plan_data": ("train",), "plan_goal_p": 0.5},
        },
        "rollout": {  # closed-loop rollouts (ttlib.eval.rollout, `bench rollouts`); the paper's rules
            "max_steps": 250, "stop_after_success": 5, "workers": 2,
            "bench_episodes": 50,   # per test set: ~6 min a method on 2 workers (~7 s per 250-step episode)
            "video_fps": 10,
        },
        "labeling": {  # automatic gesture labels (ttlib.labeling, notebook 04, `bench labeling`)
            "notebook_steps": 1500,  # the shipped detector's recipe: 2.5 to 5 min on one fp32 core
            "bench_episodes": 100,   # per test set: 6 to 9 min for 100 + 100 on one core (369 s, 557 s)
        },
    },
    "gpu": {
        "device": "cuda",
        "sim": {"image_hw": (64, 96), "control_hz": 10, "physics_hz": 240,
                "sample_episodes": 32, "bench_episodes": 200, "workers": 2},
        "edm": {
            "toy_hidden": 256, "toy_depth": 4, "toy_steps": 10_000, "toy_batch": 2048,
            "toy_lr": 1e-3, "toy_eval_samples": 100_000, "step_counts": (4, 8, 12, 18, 35, 64, 128),
            "noise_demo_steps": 5000,
            "image_hw": (64, 96), "image_channels": (64, 128, 256), "image_episodes": 32,
            "image_every": 1, "image_steps": 20_000, "image_batch": 64, "image_lr": 2e-4,
            "image_sample_steps": 35, "image_grid": 16, "image_threads": 0,
            "bench_samples": 1_000_000, "bench_train_steps": 10_000,
        },
        "vdm": {
            "frames": 8, "latent_hw": (16, 24), "text_len": 24, "mode": "VL", "target": "latents",
            "autoencoder": {"channels": (64, 128), "encoder_blocks": 2, "decoder_blocks": 2,
                            "steps": 10000, "batch_size": 64, "lr": 1e-3,
                            "decoder_finetune": {"steps": 10000, "batch_size": 64, "lr": 2e-4,
                                                 "loss": "mse", "latent_noise": 0.1}},
            "unet": {"channels": (128, 256, 256), "layers_per_block": 2,
                     "attention": (False, True, True), "head_dim": 64},
            "image_encoder_width": (64, 128, 256),
            "stage0": {"steps": 30000, "batch_size": 32, "lr": 1e-4},
            "stage1": {"steps": 30000, "batch_size": 32, "lr": 5e-5},
            "sampler": {"steps": 25, "guidance": (1.0, 3.0)},
            "fps": 7, "motion_bucket_id": 200, "noise_aug_strength": 0.1, "cond_dropout": 0.1,
            "feature_net": {"steps": 5000, "batch_size": 64},
            "gesture": {"steps": 20000, "batch_size": 32, "lr": 5e-5, "warmup_steps": 500,
                        "schedule": "cosine", "ema_decay": 0.999, "ckpt_every": 500,
                        "deictic_p": 0.5, "latent_mask_p": 0.2, "conv_in_init": "copy",
                        "motion_weight": 4.0, "block_weight": 16.0, "block_weight_all": True,
                        "end_weight": 6.0, "data": ("train", "train_wide"),
                        "reduced": {**_GESTURE_TUNED, "steps": 4000, "ckpt_every": 500, "pointer": True}},
            # the AVDC-like baseline (ttlib.vdm.pixel): stage 0's budget, from scratch
            "avdc_like": {"steps": 30000, "batch_size": 32, "lr": 1e-4, "warmup_steps": 500,
                          "schedule": "cosine", "ema_decay": 0.999, "ckpt_every": 1000},
        },
        "policy": {  # the paper's width: ResNet-18's own channels (64 .. 512) and 512-wide tokens
            "chunk": 10, "num_goals": 14, "dim": 512, "resnet_width": 64, "tokens": 16,
            "enc_layers": 4, "dec_layers": 7, "heads": 8, "ffn": 2048, "dropout": 0.1,
            "constant_action_std": 1e-3,   # roll / pitch left out of the loss (ttlib.policy.settings)
            "gripper_state": True,         # the fingers' opening with the pose (see the laptop profile)
            "steps": 20000, "batch_size": 32, "lr": 1e-4, "weight_decay": 1e-4, "grad_clip": 1.0,
            "ablation": {"steps": 10000, "batch_size": 32, "samples_per_plan": 8, "lr": 1e-4,
                         "schedule": "cosine", "warmup_steps": 500, "ckpt_every": 1000, "data": ("train",)},
            "plan_tuning": {"steps": 3000, "batch_size": 32, "samples_per_plan": 8, "lr": 1e-4,
                            "schedule": "cosine", "warmup_steps": 100, "ckpt_every": 500,
                            "data": ("train", "perturbed"), "plan_data": ("train",), "plan_goal_p": 0.5},
        },
        "rollout": {  # closed-loop rollouts (ttlib.eval.rollout, `bench rollouts`); the paper's rules
            "max_steps": 250, "stop_after_success": 5, "workers": 2,
            "bench_episodes": 100,   # the paper's 100 held-out scenes per test set
            "video_fps": 10,
        },
        "labeling": {  # automatic gesture labels (ttlib.labeling, notebook 04, `bench labeling`)
            "notebook_steps": 1500,
            "bench_episodes": 100,
        },
    },
}
PROFILE_NAMES = tuple(_PROFILES)


def _namespace(d):
    if isinstance(d, dict):
        return SimpleNamespace(**{k: _namespace(v) for k, v in d.items()})
    return d


def profile_name() -> str:
    """The active profile's name: ``$TT_PROFILE`` or ``laptop``."""
    name = os.environ.get("TT_PROFILE", "laptop")
    if name not in _PROFILES:
        raise ValueError(f"TT_PROFILE={name!r} is not a profile; expected one of {PROFILE_NAMES}")
    return name


def profile(name: str | None = None) -> SimpleNamespace:
    """All sizes of one profile, as attributes: ``profile().sim.image_hw``."""
    name = name or profile_name()
    if name not in _PROFILES:
        raise ValueError(f"unknown profile {name!r}; expected one of {PROFILE_NAMES}")
    ns = _namespace(_PROFILES[name])
    ns.name = name
    return ns


def profile_dict(name: str | None = None) -> dict:
    """The same profile as plain data (for provenance JSON)."""
    import copy

    name = name or profile_name()
    return copy.deepcopy(_PROFILES[name])


def bf16_supported() -> bool:
    """True where bf16 matrix work is fast on this CPU (AMX or AVX512-BF16): then train in bf16."""
    if os.environ.get("TT_FP32") == "1":
        return False
    try:
        flags = Path("/proc/cpuinfo").read_text()
    except OSError:
        return False
    return ("amx_bf16" in flags) or ("avx512_bf16" in flags)


def num_threads() -> int:
    """Cores this process may use."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:
        return os.cpu_count() or 1
