"""The gesture branch at one reduced budget: the paper's ablations (its Table 5) and the branch
trained on automatic labels (notebook 04), each beside the full design at the same budget.

The shipped V+L+G took five phases (2.6 hours on one core). An ablation must train every variant
the same way, so each here is one run of the profile's ``vdm.gesture.reduced`` settings from a
fresh branch beside the shipped V+L UNet: the tuned UNet copy and the pointer from the first step
(the two parts without which "put this to there" aligned 1 to 3 plans of 16), the locator's losses,
and a short cosine. The variants change one thing each:

=================  =====================================================================
``full``           the course's design (the concatenated inputs, latent mask p = 0.2, squares of
                   the official size), on the recorded gesture points
``naive``          the naive ControlNet: the branch sees the gesture latents alone
``no_latent_mask`` the first-frame latent is never masked on the branch side (p = 0)
``half_squares``   gesture squares of half the side
``double_squares`` gesture squares of twice the side
``auto_labels``    the full design on the automatic labels of ``ttlib.labeling`` (the episodes
                   its filters reject are left out), instead of the recorded points
``full_seed1``     the full design again from another seed: how far two runs of one design differ,
                   the yardstick for every other row
=================  =====================================================================

``python -m ttlib bench ablations`` (``ttlib.bench.ablations``) plans every held-out scene with the
deictic prompt and the recorded gesture and asks the judge whether the plan moved the gestured block
to its goal, in distribution and OOD, and scores the in-distribution plans' video quality (PSNR,
SSIM, FD) against the expert's video.
"""
from __future__ import annotations

from pathlib import Path

VARIANTS = {
    "full": {},
    "naive": {"inputs": "gesture"},
    "no_latent_mask": {"latent_mask_p": 0.0},
    "half_squares": {"square_scale": 0.5},
    "double_squares": {"square_scale": 2.0},
    "auto_labels": {},
    "full_seed1": {},
}
SEEDS = {"full_seed1": 1}   # every other variant trains from seed 0


def _check(name: str) -> None:
    if name not in VARIANTS:
        raise ValueError(f"unknown variant {name!r}: choose from {', '.join(VARIANTS)}")


def run_dir(name: str) -> Path:
    """Where a variant's run lives (it resumes from there)."""
    from ttlib import config

    _check(name)
    return config.RUNS / "ablations" / name


def reduced_settings(profile_name: str | None = None) -> dict:
    """The profile's one-phase budget shared by every variant (``vdm.gesture.reduced``)."""
    from ttlib.config import profile_dict

    return dict(profile_dict(profile_name)["vdm"]["gesture"]["reduced"])


def training_episodes(name: str, profile_name: str | None = None):
    """The demonstrations a variant trains on, and for ``auto_labels`` the labels' yield."""
    from ttlib.vdm.gesture_training import gesture_demonstrations

    _check(name)
    eps = gesture_demonstrations(profile_name)
    if name != "auto_labels":
        return eps, None
    from ttlib.labeling.pipeline import auto_labelled

    kept, labels = auto_labelled(eps)
    return kept, {"episodes": len(eps), "kept": len(kept),
                  "rejected": [lab.to_dict() for lab in labels if not lab.ok]}


def train_variant(name: str, profile_name: str | None = None, progress: bool = True, directory=None):
    """Train one variant at the reduced budget beside the shipped V+L model (resumes); returns
    ``ttlib.train.fit``'s TrainResult. The run's checkpoint is ``<run dir>/checkpoint.pt``."""
    from ttlib.vdm.gesture_training import train_gesture_branch
    from ttlib.vdm.sampling import checkpoint_path, default_autoencoder

    from ttlib import config

    eps, _ = training_episodes(name, profile_name)
    s = reduced_settings(profile_name)
    # the same frames' latents as the shipped recipe's stage (one file per episode, by fingerprint)
    cache = config.RUNS / "controlnet" / "latent_cache"
    return train_gesture_branch(checkpoint_path("vdm_VL"), eps, default_autoencoder(),
                                run_dir=directory or run_dir(name), settings=s, branch=dict(VARIANTS[name]),
                                steps=s["steps"], profile_name=profile_name, progress=progress,
                                cache_dir=cache, seed=SEEDS.get(name, 0))
