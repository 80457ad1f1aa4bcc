"""DiVA at one budget: the paper's two ablations (its supplement's DiVA figure), the number of
goal frames N and temporal noise, measured on the V+L+G model's imagined plans.

An ablation must train every variant the same way, so each here is one run of the profile's
``policy.ablation`` budget from scratch, on the same demonstrations. In the laptop profile that
budget is the shipped DiVA's own recipe (its three legs, 8,500 steps): at half of the first leg
(2,500 steps) no variant placed more than 3 of 200 test scenes, and the course's design placed 0
of 10 on the expert's own video, so only pick told the variants apart
(results/rollouts_diva_ablations_half_leg.json). The variants change one thing each:

=================  =====================================================================
``n1``             one goal frame: the demonstration's last (the paper's N = 1, "just the last
                   frame"; temporal noise would draw any frame of the demonstration, so it is off)
``n2``, ``n4``     two or four goal frames, with temporal noise
``n8``             the course's design: eight goal frames (every frame of a plan), with temporal
                   noise (at the laptop budget, the shipped DiVA's recipe trained again)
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


def budget_legs(profile_name: str | None = None) -> list[dict]:
    """The profile's one budget shared by every variant (``policy.ablation``): one phase spec, or a
    sequence of legs, each leg starting from the last one's weights."""
    from ttlib.config import profile_dict
    from ttlib.policy.training import as_legs

    spec = profile_dict(profile_name)["policy"].get("ablation")
    if not spec:
        raise ValueError(f"the {profile_name or 'active'} profile has no policy.ablation budget: add one "
                         f"(see the laptop profile in ttlib/config.py) or use TT_PROFILE=laptop")
    return as_legs(spec)


def run_dir(name: str) -> Path:
    """Where a variant's run lives (each leg in ``leg<i>``; it resumes from there)."""
    from ttlib import config

    _check(name)
    return config.RUNS / "diva_ablations" / name


def leg_dir(name: str, leg: int) -> Path:
    """The run folder of one leg of a variant."""
    return run_dir(name) / f"leg{leg}"


def checkpoint(name: str, profile_name: str | None = None) -> Path:
    """A variant's checkpoint, its last leg trained to the end; FileNotFoundError naming the stage
    that trains it (a run stopped part way is refused too: it would be measured against finished
    ones)."""
    from ttlib.train import load_checkpoint

    legs = budget_legs(profile_name)
    path = leg_dir(name, len(legs) - 1) / "checkpoint.pt"
    stage = "`python -m ttlib reproduce --stages train_diva_ablations`"
    if not path.is_file():
        raise FileNotFoundError(f"DiVA variant {name!r} is not trained to the end of its {len(legs)} leg(s) "
                                f"({path} is missing): run {stage}")
    ckpt = load_checkpoint(path)
    done, want = int(ckpt.get("step", 0)), int(ckpt.get("train_config", {}).get("steps", 0))
    if done < want:
        raise FileNotFoundError(f"DiVA variant {name!r} is at step {done} of {want}: run {stage} to "
                                f"finish it")
    return path


def variant_legs(name: str, profile_name: str | None = None) -> tuple[list[dict], bool]:
    """(the budget's legs, temporal noise) of one variant: every leg's ``data``, ``model`` and
    training settings as the budget has them, with the variant's one change."""
    _check(name)
    change = VARIANTS[name]
    legs = budget_legs(profile_name)
    for leg in legs:
        leg["model"] = {**leg.get("model", {}), "num_goals": change["num_goals"]}
    return legs, bool(change.get("temporal_noise", True))


def train_variant(name: str, profile_name: str | None = None, progress: bool = True):
    """Train one variant on the budget's demonstration folders (runs/data/<folder>), leg after leg;
    resumes. Returns the last leg's result, its ``wall_time_s`` the legs' sum."""
    from ttlib.policy.training import train_legs

    legs, noise = variant_legs(name, profile_name)
    return train_legs("diva", legs, lambda i: leg_dir(name, i), name=f"ablation {name}",
                      profile_name=profile_name, temporal_noise=noise, progress=progress)
