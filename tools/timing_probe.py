"""Is what the plans lose where things move a matter of timing?

    python tools/timing_probe.py [--split val] [--skip 344] [--episodes 24] [--stretch 0.7,...,1.3]

One V+L plan per scene (the shipped model, regular prompt, `generate`'s defaults). The expert's
clip is T frames at uniform times of the whole episode; a plan that does the right thing a little
early or late loses SSIM where things move. So each plan is also compared with the expert's episode
read at stretched times, frame k at fraction min(1, s * k / (T - 1)) of the episode
(`stretched_indices`), for each stretch s. Printed per s: SSIM of frames 1..T-1; then the SSIM if
each scene got its best s (an oracle on timing: an upper bound on what timing alone could win).
"""
from __future__ import annotations

import argparse

import numpy as np
import torch


def stretched_indices(num_frames: int, length: int, stretch: float) -> np.ndarray:
    """Indices into an episode of ``length`` frames for a clip of ``num_frames`` whose time runs
    ``stretch`` times as fast as the uniform one (1: `subsample`'s), held at the last frame."""
    if num_frames < 2 or length < 1 or stretch <= 0:
        raise ValueError(f"need num_frames >= 2, length >= 1 and stretch > 0, got "
                         f"{num_frames}, {length}, {stretch}")
    t = np.minimum(1.0, stretch * np.arange(num_frames) / (num_frames - 1))
    return (t * (length - 1)).round().astype(int)


def main() -> None:
    from plan_quality import scene_seeds

    from ttlib.bench.vdm import _chw, record_scenes
    from ttlib.eval.video import compare_videos
    from ttlib.vdm.sampling import default_autoencoder, default_model, generate

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--split", default="val", choices=("val", "test", "train"))
    ap.add_argument("--skip", type=int, default=344)
    ap.add_argument("--episodes", type=int, default=24)
    ap.add_argument("--stretch", default="0.7,0.8,0.9,1,1.1,1.2,1.3")
    args = ap.parse_args()
    stretches = [float(s) for s in args.stretch.split(",")]
    model, ae = default_model(), default_autoencoder()
    T = model.settings["num_frames"]
    eps, _ = record_scenes(scene_seeds(args.split, args.episodes, args.skip), False, progress=False)
    plans = np.stack([generate(e.frames[0], e.prompt, seed=int(e.seed), model=model, autoencoder=ae)
                      for e in eps])
    per = {}
    for s in stretches:
        real = np.stack([np.asarray(e.frames)[stretched_indices(T, len(e.frames), s)] for e in eps])
        per[s] = np.array(compare_videos(_chw(plans[:, 1:]), _chw(real[:, 1:]))["ssim_per_video"])
        print(f"stretch {s:g}: SSIM of frames 1..T-1 {per[s].mean():.3f}")
    table = np.stack([per[s] for s in stretches])               # (S, N)
    best = table.max(0)
    counts = {s: int((table.argmax(0) == i).sum()) for i, s in enumerate(stretches)}
    print(f"# {len(eps)} scenes ({args.split}, from {args.skip}); best stretch per scene: {counts}")
    print(f"each scene at its best stretch: {best.mean():.3f} (uniform time: {per[1.0].mean():.3f})"
          if 1.0 in per else f"each scene at its best stretch: {best.mean():.3f}")


if __name__ == "__main__":
    torch.set_grad_enabled(False)
    main()
