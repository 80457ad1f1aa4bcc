"""The course's video feature network for TTFD (see ``ttlib.eval.video``), trained on real clips.

It learns from ground-truth training clips only (never from generated videos, never from test
scenes): whether a clip runs forward, backward or shuffled, and which relation its task has
("in front of", "on top of", ...). Both need it to see where the blocks go, which is what a
Frechet distance between real and imagined plans should be sensitive to.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
import torch

from ttlib.eval.alignment import subsample
from ttlib.eval.video import VideoFeatureNet, train_feature_net


def relation_label(episode) -> int:
    from ttlib.sim.tasks import RELATIONS

    return RELATIONS.index(episode.task["relation"])


def train_course_feature_net(episodes, run_dir=None, steps: int | None = None,
                             profile_name: str | None = None, progress: bool = True):
    """Train on the ground-truth clips of ``episodes`` (a folder or a list); returns fit's result."""
    from ttlib.config import profile_dict
    from ttlib.data.episodes import load_folder

    v = profile_dict(profile_name)["vdm"]
    eps = load_folder(episodes, ood=False) if isinstance(episodes, (str, Path)) else list(episodes)
    clips = torch.from_numpy(np.stack([subsample(e.frames, v["frames"]) for e in eps])).permute(0, 1, 4, 2, 3)
    relations = torch.tensor([relation_label(e) for e in eps])
    f = v["feature_net"]
    _, res = train_feature_net(clips.contiguous(), relations, steps=steps or f["steps"], run_dir=run_dir,
                               batch_size=f["batch_size"], progress=progress)
    return res


def load_feature_net(path) -> VideoFeatureNet:
    from ttlib.train import load_checkpoint

    ckpt = load_checkpoint(path)
    cfg = ckpt.get("config", {}).get("feature_net")
    if cfg is None:
        raise ValueError(f"{path} is not a feature-net checkpoint (no 'feature_net' in its config)")
    net = VideoFeatureNet(**cfg)
    net.load_state_dict(ckpt["model"])
    return net.eval().requires_grad_(False)
