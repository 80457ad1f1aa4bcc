"""DiVA fine-tuned on imagined plans: the policy the video rows act with, when it serves them better.

DiVA learns from the expert's own frames, and on them it places 0.95. On the V+L+G model's plans of
the same scenes it places less, and most of its failures are plans the judge passes: an imagined
plan draws the arm, the block and the turned gripper a little off (the grasp-yaw head errs by a
median 17-25 degrees on imagined plans, 1 degree on the expert's frames), and DiVA follows the
drawing. The paper trains DiVA on real videos only. This module tries the other way:

1. for each demonstration of a training folder, the video model's plan of its scene (its first frame,
   its deictic prompt "put this to there" and its recorded gesture, the plan's seed the episode's),
   made once and cached (:class:`ttlib.eval.rollout.VideoPlanner`'s ``cache_dir``);
2. from the shipped DiVA, a short fine-tune on the same demonstrations where each drawn plan's goal
   frames are, with probability ``plan_goal_p``, the imagined plan's frames instead of the demo's
   (``PolicyDataset.set_plan_goals``); the labels stay the expert's actions. Half the plans are still
   the demo's own, so DiVA keeps what it does on real video.

The plans come from training scenes only (seeds below 1,000,000), so no held-out scene is seen. The
profile's ``policy.plan_tuning`` holds the recipe; ``python -m ttlib reproduce --stages
train_diva_plans`` runs it and writes ``runs/policy/diva_plans/checkpoint.pt``.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

PLANNER = "vdm_VLG"           # the plans DiVA fine-tunes on: the V+L+G model's, as video-vlg acts on


def run_dir() -> Path:
    from ttlib import config

    return config.RUNS / "policy" / "diva_plans"


def recipe(profile_name: str | None = None) -> dict:
    """The profile's ``policy.plan_tuning`` section (KeyError naming it when a profile has none)."""
    from ttlib import config

    section = config.profile_dict(profile_name)["policy"]
    if "plan_tuning" not in section:
        raise KeyError(f"the {profile_name or config.profile_name()} profile has no policy.plan_tuning recipe")
    return section["plan_tuning"]


def _one_thread() -> None:
    """Pool initializer: one torch thread per worker (the cores belong to the pool)."""
    import torch

    torch.set_num_threads(1)


def _plan_job(job):
    """One episode's plan (in a worker process: the planner and its cache travel pickled)."""
    planner, key, first_frame, gesture, seed = job
    return key, planner(first_frame, key[1], gesture, seed=seed)


def training_plans(episodes, planner=None, workers: int = 1, progress: bool = True) -> dict:
    """``{(seed, deictic prompt): (T, H, W, 3) uint8 plan}`` for each in-distribution training episode:
    the planner's plan of its first frame, deictic prompt and recorded gesture. Plans are cached
    (runs/plans by default), so a second call, or a run cut short and started again, reads them back."""
    from tqdm.auto import tqdm

    from ttlib import config
    from ttlib.eval.rollout import VideoPlanner

    planner = planner or VideoPlanner(PLANNER, cache_dir=config.RUNS / "plans")
    if not planner.gesture:
        raise ValueError(f"training plans use the gesture points: {planner.name} has no gesture branch")
    jobs = []
    for ep in episodes:
        if int(ep.seed) >= config.seed_range("val")[0]:
            raise ValueError(f"episode seed {ep.seed} is not a training seed: plans for fine-tuning come "
                             f"from training scenes only")
        g = ep.gesture
        jobs.append((planner, (int(ep.seed), ep.deictic_prompt), np.asarray(ep.frames[0]),
                     (tuple(map(float, g["pick_px"])), tuple(map(float, g["place_px"]))), int(ep.seed)))
    out = {}
    bar = tqdm(total=len(jobs), desc="training plans", unit="plan", disable=not progress)
    try:
        if workers <= 1:
            for job in jobs:
                key, plan = _plan_job(job)
                out[key] = plan
                bar.update(1)
        else:
            import multiprocessing as mp

            with mp.get_context("spawn").Pool(workers, _one_thread) as pool:
                for key, plan in pool.imap_unordered(_plan_job, jobs):
                    out[key] = plan
                    bar.update(1)
    finally:
        bar.close()
    return out


def train_plan_tuned(init=None, profile_name: str | None = None, workers: int = 1, progress: bool = True,
                     planner=None):
    """Plans for the recipe's ``plan_data`` folders (by ``planner``, default the V+L+G model with
    runs/plans as its cache), then the fine-tune from ``init`` (default: the shipped DiVA) on its
    ``data`` folders; resumes from ``run_dir()``. Returns fit's TrainResult."""
    from ttlib import config
    from ttlib.data.episodes import load_folder
    from ttlib.eval.rollout import default_checkpoint
    from ttlib.policy.training import train_phase

    spec = dict(recipe(profile_name))
    plan_folders = spec.pop("plan_data")
    p = float(spec.pop("plan_goal_p"))
    plans = {}
    for name in plan_folders:
        folder = config.RUNS / "data" / name
        if not (folder / "manifest.json").is_file():
            raise FileNotFoundError(f"plan tuning plans runs/data/{name}'s scenes: run `python -m ttlib "
                                    f"reproduce --stages record_{name}` first")
        plans.update(training_plans(load_folder(folder, ood=False), planner, workers=workers,
                                    progress=progress))
    init = init or default_checkpoint("diva")
    return train_phase("diva", spec, run_dir(), init=init, name="plan tuning", profile_name=profile_name,
                       progress=progress, plan_goals=plans, plan_goal_p=p)
