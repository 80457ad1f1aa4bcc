"""Training a policy (DiVA or an ACT baseline) on recorded demonstrations, and loading it back.

    res = train_policy("diva", episodes_dir, steps=2000, run_dir=RUNS / "diva")
    policy = load_policy(res.checkpoint)

The action and pose normalisers are fitted on the training episodes before the first step; they are
buffers of the model, so the checkpoint carries them with the weights.
"""
from __future__ import annotations

import dataclasses
import functools

from pathlib import Path

import torch

from .act import ACT
from .base import policy_loss
from .dataset import PolicyDataset
from .diva import DiVA
from .settings import PolicyConfig

CHECKPOINT_KEY = "policy"   # where the PolicyConfig sits inside the checkpoint's config


def make_policy(config: PolicyConfig | dict):
    """The model a config describes: DiVA for kind 'diva', else the matching ACT baseline."""
    cfg = PolicyConfig.coerce(config)
    return DiVA(cfg) if cfg.kind == "diva" else ACT(cfg)


def dataset_for(cfg: PolicyConfig, episodes, temporal_noise: bool = True,
                limit: int | None = None) -> PolicyDataset:
    """A PolicyDataset with the fields this kind of policy reads (episodes: a folder, a list of
    folders, or a list of loaded episodes; ``limit`` applies to each folder)."""
    if isinstance(episodes, (str, Path)):
        episodes = [episodes]
    if isinstance(episodes, (list, tuple)) and episodes and all(isinstance(e, (str, Path)) for e in episodes):
        from ttlib.data.episodes import load_folder

        loaded = []
        for folder in episodes:
            eps = load_folder(folder, limit=limit, ood=False, share_frames=_in_runs(folder))
            if not eps:
                raise ValueError(f"{folder} lists no in-distribution episodes")
            loaded += eps
        episodes, limit = loaded, None
    if isinstance(episodes, (str, Path)):
        return PolicyDataset.from_folder(episodes, limit=limit, kind=cfg.kind, chunk=cfg.chunk,
                                         num_goals=cfg.num_goals, temporal_noise=temporal_noise,
                                         text_len=cfg.text_len, gripper_state=cfg.gripper_state,
                                         velocity_state=cfg.velocity_state,
                                         velocity_noise=cfg.velocity_noise, action_frame=cfg.action_frame)
    return PolicyDataset(list(episodes)[:limit], kind=cfg.kind, chunk=cfg.chunk, num_goals=cfg.num_goals,
                         temporal_noise=temporal_noise, text_len=cfg.text_len,
                         gripper_state=cfg.gripper_state, velocity_state=cfg.velocity_state,
                         velocity_noise=cfg.velocity_noise, action_frame=cfg.action_frame)


def _in_runs(folder) -> bool:
    """Whether a folder lies in the scratch space (runs/), where the trainings that read the same
    demonstrations side by side share one decompressed copy of their frames (load_folder's
    share_frames); the shipped sample folder is never written to."""
    from ttlib import config

    try:
        Path(folder).resolve().relative_to(Path(config.RUNS).resolve())
    except ValueError:
        return False
    return True


def train_policy(kind: str, episodes_dir, steps: int | None = None, *, run_dir=None,
                 profile_name: str | None = None, temporal_noise: bool = True, seed: int = 0,
                 batch_size: int | None = None, lr: float | None = None,
                 weight_decay: float | None = None, limit: int | None = None,
                 progress: bool = True, init=None, phase: dict | None = None,
                 plan_goals: dict | None = None, plan_goal_p: float = 0.5, **model_overrides):
    """Train one policy with ttlib.train.fit; returns fit's TrainResult (res.model, res.losses, ...).

    kind: 'diva', 'act_v', 'act_vl' or 'act_vlg'. episodes_dir: a folder of episodes, a list of
    folders (e.g. the clean and the perturbed demonstrations), or a list of loaded episodes;
    `limit` keeps the first few (of each folder); OOD scenes are skipped. Sizes and unset training
    settings come from the profile's `policy` section; keyword overrides change model sizes.
    init: a checkpoint whose weights (and action/pose normalisers) start the run; phase: training
    settings that replace the profile's (steps, batch_size, samples_per_plan, start_samples, lr,
    schedule, action_weights, l2_weights, grasp_yaw_weight), e.g. the profile's ``finetune`` phase.
    Without a phase every kind trains with the profile's phase-1 settings. plan_goals: imagined plans
    by (seed, deictic prompt), used as a DiVA sample's goal frames with probability plan_goal_p
    (PolicyDataset.set_plan_goals; ttlib.policy.plan_tuning).
    """
    from ttlib.config import profile_dict, repo_relative
    from ttlib.train import TrainConfig, fit

    train_settings = profile_dict(profile_name)["policy"]
    if phase:
        train_settings = {**train_settings, **phase}
    cfg = PolicyConfig.from_profile(kind, profile_name, **model_overrides)
    data = dataset_for(cfg, episodes_dir, temporal_noise, limit)
    data.samples_per_plan = int(train_settings.get("samples_per_plan", 1))
    data.grasp_yaw_labels = bool(cfg.grasp_yaw_head)
    with_plans = data.set_plan_goals(plan_goals, plan_goal_p) if plan_goals else 0
    if plan_goals and not with_plans:
        raise ValueError(f"none of the {len(plan_goals)} plans belongs to an episode of this run's data")
    if train_settings.get("start_samples"):
        data.start_samples = tuple(int(v) for v in train_settings["start_samples"])
    model = make_policy(cfg)
    if init is None:
        model.fit_normalizers(data.all_actions(), data.all_poses())
    else:   # the normalisers are buffers: they come with the weights
        from ttlib.train import load_checkpoint

        start = load_checkpoint(init)
        theirs = start.get("config", {}).get(CHECKPOINT_KEY)
        theirs = None if theirs is None else PolicyConfig.from_dict(theirs)
        def same(k):   # the action frame may change from one phase to the next: same weights, other labels
            return k in ("action_frame", "yaw_control") or getattr(cfg, k) == getattr(theirs, k)

        if theirs is not None and not all(same(k) for k in dataclasses.asdict(theirs)):
            diffs = [f"{k}: init has {v!r}, this run {getattr(cfg, k)!r}"
                     for k, v in dataclasses.asdict(theirs).items() if not same(k)]
            raise ValueError(f"{init} holds another policy configuration than this run's:\n  "
                             + "\n  ".join(diffs) + "\npass the same model settings to every phase")
        model.load_state_dict(start["ema"] if start.get("ema") is not None else start["model"])
    tcfg = TrainConfig(
        steps=train_settings["steps"] if steps is None else steps,
        batch_size=batch_size or train_settings["batch_size"],
        lr=lr or train_settings["lr"],
        weight_decay=train_settings["weight_decay"] if weight_decay is None else weight_decay,
        grad_clip=train_settings.get("grad_clip"), warmup_steps=train_settings.get("warmup_steps", 0),
        schedule=train_settings.get("schedule", "constant"),
        ema_decay=train_settings.get("ema_decay"),
        ckpt_every=train_settings.get("ckpt_every", 0), seed=seed, desc=f"{kind} policy",
        progress=progress)
    provenance = {CHECKPOINT_KEY: cfg.to_dict(), "temporal_noise": temporal_noise,
                  "episodes": len(data.actions), "samples": len(data),
                  "samples_per_plan": data.samples_per_plan,
                  "start_samples": getattr(data, "start_samples", None)}
    if plan_goals:
        provenance.update({"episodes_with_plans": with_plans, "plan_goal_p": float(plan_goal_p)})
    if init is not None:
        provenance["init"] = str(repo_relative(init))
    weights = {k: tuple(float(v) for v in train_settings[k]) for k in ("action_weights", "l2_weights")
               if train_settings.get(k) is not None}
    if train_settings.get("grasp_yaw_weight"):
        if not cfg.grasp_yaw_head:
            raise ValueError("the phase sets grasp_yaw_weight but the policy has no grasp_yaw_head")
        weights["grasp_yaw_weight"] = float(train_settings["grasp_yaw_weight"])
    loss_fn = functools.partial(policy_loss, **weights) if weights else policy_loss
    provenance.update(weights)
    return fit(model, loss_fn, data.sample, tcfg, run_dir=run_dir, config=provenance)


def train_phase(kind: str, spec: dict, run_dir, init=None, name: str = "training", **kwargs):
    """One phase of a profile's recipe: its episode folders (``data``, under runs/data), its model
    settings (``model``, e.g. the action frame), the rest its training settings; keyword arguments
    go on to :func:`train_policy` (e.g. ``temporal_noise``, ``profile_name``)."""
    from ttlib import config

    folders = spec.get("data", ("train",))
    for d in folders:
        if not (config.RUNS / "data" / d).is_dir():
            raise FileNotFoundError(f"The {kind} policy's {name} phase trains on runs/data/{d}, which is "
                                    f"not there: run `python -m ttlib reproduce --stages record_{d}` first")
    phase = {k: v for k, v in spec.items() if k not in ("data", "model")}
    return train_policy(kind, [config.RUNS / "data" / d for d in folders], run_dir=run_dir, init=init,
                        phase=phase, **kwargs, **spec.get("model", {}))


def as_legs(spec) -> list[dict]:
    """A recipe written as one phase spec or as a sequence of legs, as a list of legs (copies)."""
    return [dict(leg) for leg in ([spec] if isinstance(spec, dict) else spec)]


def train_legs(kind: str, legs, leg_dir, name: str = "training", **kwargs):
    """Train ``legs`` one after another (:func:`train_phase`), each starting from the last one's
    weights, leg ``i`` in ``leg_dir(i)``; each resumes. Returns the last leg's result with
    ``wall_time_s`` the legs' sum."""
    legs = as_legs(legs)
    res, wall = None, 0.0
    for i, leg in enumerate(legs):
        res = train_phase(kind, leg, leg_dir(i), None if res is None else res.checkpoint,
                          name=name if len(legs) == 1 else f"{name}, leg {i + 1} of {len(legs)}", **kwargs)
        wall += res.wall_time_s
    res.wall_time_s = wall
    return res


def load_policy(path: str | Path, expect: PolicyConfig | dict | None = None):
    """A trained policy from its checkpoint (weights and normalisers), in eval mode.

    With `expect`, a checkpoint made with another configuration is refused with the differences.
    """
    from ttlib.train import load_checkpoint

    ckpt = load_checkpoint(path)
    stored = ckpt.get("config", {}).get(CHECKPOINT_KEY)
    if stored is None:
        raise ValueError(f"{path} is not a policy checkpoint (no '{CHECKPOINT_KEY}' in its config)")
    cfg = PolicyConfig.from_dict(stored)
    if expect is not None:
        want = PolicyConfig.coerce(expect).to_dict()
        diffs = [f"{k}: checkpoint has {stored.get(k)!r}, expected {v!r}"
                 for k, v in want.items() if _plain(stored.get(k)) != _plain(v)]
        if diffs:
            raise ValueError(f"{path} holds another policy configuration:\n  " + "\n  ".join(diffs))
    model = make_policy(cfg)
    state = ckpt["ema"] if ckpt.get("ema") is not None else ckpt["model"]
    model.load_state_dict(state)
    return model.eval()


def _plain(v):
    return list(v) if isinstance(v, tuple) else v


@torch.no_grad()
def validation_l1(model, dataset: PolicyDataset, batches: int = 10, batch_size: int = 16,
                  seed: int = 0) -> float:
    """Mean L1 (normalised actions) over random held-out samples: the paper picks its checkpoint
    by the lowest validation error."""
    g = torch.Generator().manual_seed(seed)
    was = model.training
    model.eval()
    total = 0.0
    for _ in range(batches):
        total += float(policy_loss(model, dataset.sample(batch_size, g))[0])
    model.train(was)
    return total / batches
