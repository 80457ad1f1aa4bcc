"""DiVA at one reduced budget: the paper's two ablations (its supplement's DiVA figure), the number
of goal frames N and temporal noise, measured on the V+L+G model's imagined plans.

The shipped DiVA took three legs (8,500 steps). An ablation must train every variant the same way,
so each here is one run of the profile's ``policy.ablation`` settings (the first leg's recipe, on
the same demonstrations, for fewer steps) from scratch. The variants change one thing each:

=================  =====================================================================
``n1``             one goal frame: the demonstration's last (the paper's N = 1, "just the last
                   frame"; temporal noise would draw any frame of the demonstration, so it is off)
``n2``, ``n4``     two or four goal frames, with temporal noise
``n8``             the course's design at this budget: eight goal frames (every frame of a plan),
                   with temporal noise
``n8_no_noise``    eight evenly spaced goal frames, always the same ones: no temporal noise
=================  =====================================================================

``python -m ttlib bench rollouts --ablation n-goals`` (or ``temporal-noise``) rolls each variant out
on the held-out scenes with the V+L+G model's plans for the deictic prompt and the scene's gesture;
the plans are made once and cached (``ttlib.eval.rollout.VideoPlanner``'s ``cache_dir``), so every
variant acts on exactly the same plans.
"""
from __future__ import annotations

from pathlib import Path

VARIANTS = {
    "n1": {"num_goals": 1, "temporal_noise": False},
    "n2": {"num_goals": 2},
    "n4": {"num_goals": 4},
    "n8": {"num_goals": 8},
    "n8_no_noise": {"num_goals": 8, "temporal_noise": False},
}
# what each `bench rollouts --ablation` compares
STUDIES = {"n-goals": ("n1", "n2", "n4", "n8"), "temporal-noise": ("n8", "n8_no_noise")}


def _check(name: str) -> None:
    if name not in VARIANTS:
        raise ValueError(f"unknown DiVA variant {name!r}: choose from {', '.join(VARIANTS)}")


def study_variants(study: str) -> tuple[str, ...]:
    """The variants one ablation compares (``n-goals`` or ``temporal-noise``)."""
    if study not in STUDIES:
        raise ValueError(f"unknown DiVA ablation {study!r}: choose from {', '.join(STUDIES)}")
    return STUDIES[study]


def run_dir(name: str) -> Path:
    """Where a variant's run lives (it resumes from there)."""
    from ttlib import config

    _check(name)
    return config.RUNS / "diva_ablations" / name


def checkpoint(name: str) -> Path:
    """A variant's checkpoint, trained to the end of its budget; FileNotFoundError naming the stage
    that trains it (a run stopped part way is refused too: it would be measured against finished
    ones)."""
    from ttlib.train import load_checkpoint

    path = run_dir(name) / "checkpoint.pt"
    stage = "`python -m ttlib reproduce --stages train_diva_ablations`"
    if not path.is_file():
        raise FileNotFoundError(f"DiVA variant {name!r} is not trained ({path} is missing): run {stage}")
    ckpt = load_checkpoint(path)
    done, want = int(ckpt.get("step", 0)), int(ckpt.get("train_config", {}).get("steps", 0))
    if done < want:
        raise FileNotFoundError(f"DiVA variant {name!r} is at step {done} of {want}: run {stage} to "
                                f"finish it")
    return path


def ablation_settings(profile_name: str | None = None) -> dict:
    """The profile's one-run budget shared by every variant (``policy.ablation``)."""
    from ttlib.config import profile_dict

    spec = profile_dict(profile_name)["policy"].get("ablation")
    if not spec:
        raise ValueError(f"the {profile_name or 'active'} profile has no policy.ablation budget: add one "
                         f"(see the laptop profile in ttlib/config.py) or use TT_PROFILE=laptop")
    return dict(spec)


def variant_spec(name: str, profile_name: str | None = None) -> tuple[dict, bool]:
    """(phase spec, temporal noise) of one variant: the shared budget (its ``data``, ``model`` and
    training settings) with the variant's one change."""
    _check(name)
    spec = ablation_settings(profile_name)
    change = VARIANTS[name]
    spec["model"] = {**spec.get("model", {}), "num_goals": change["num_goals"]}
    return spec, bool(change.get("temporal_noise", True))


def train_variant(name: str, profile_name: str | None = None, progress: bool = True):
    """Train one variant on the budget's demonstration folders (runs/data/<folder>); resumes."""
    from ttlib.policy.training import train_phase

    spec, noise = variant_spec(name, profile_name)
    return train_phase("diva", spec, run_dir(name), name=f"ablation {name}", profile_name=profile_name,
                       temporal_noise=noise, progress=progress)
