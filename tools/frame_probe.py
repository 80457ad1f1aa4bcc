"""Where in time do the plans win or lose SSIM against copying the first frame? (session 26)

    python tools/frame_probe.py [--split val] [--skip 344] [--episodes 24]

One V+L plan per scene (the shipped model, regular prompt, `generate`'s defaults, keep_still
included). For each of frames 1..T-1, pooled over the scenes (`ttlib.eval.video.ssim_by_frame`):
the SSIM over all of SSIM's windows, over those where the expert's clip changed nothing (still)
and over those where it changed something (moving), for copying and for the plans.
"""
from __future__ import annotations

import argparse

import numpy as np
import torch


def main() -> None:
    from plan_quality import scene_seeds

    from ttlib.bench.vdm import _chw, record_scenes
    from ttlib.eval.alignment import subsample
    from ttlib.eval.video import ssim_by_frame
    from ttlib.vdm.sampling import default_autoencoder, default_model, generate

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--split", default="val", choices=("val", "test", "train"))
    ap.add_argument("--skip", type=int, default=344)
    ap.add_argument("--episodes", type=int, default=24)
    ap.add_argument("--threads", type=int, default=2)
    args = ap.parse_args()
    if args.skip < 0 or args.episodes < 1:
        ap.error("--skip must be at least 0 and --episodes at least 1")
    torch.set_num_threads(args.threads)
    model, ae = default_model("vdm_VL"), default_autoencoder()
    T = model.settings["num_frames"]
    seeds = scene_seeds(args.split, args.episodes, args.skip)
    eps, _ = record_scenes(seeds, False, progress=False)
    real = np.stack([subsample(e.frames, T) for e in eps])
    plans = np.stack([generate(e.frames[0], e.prompt, seed=int(e.seed), model=model, autoencoder=ae)
                      for e in eps])
    copy = np.repeat(real[:, :1], T, 1)
    rows = {"copy": ssim_by_frame(_chw(copy), _chw(real)), "V+L": ssim_by_frame(_chw(plans), _chw(real))}
    print(f"shipped V+L: {len(eps)} {args.split} scenes (seeds {seeds[0]}-{seeds[-1]}); SSIM per frame, "
          f"all windows (still / moving), moving share")
    print("| frame | copy | V+L | V+L minus copy | moving share |")
    print("|---|---|---|---|---|")
    for c, v in zip(rows["copy"], rows["V+L"]):
        print(f"| {c['frame']} | {c['ssim']:.3f} ({c['still']:.3f} / {c['moving']:.3f}) | "
              f"{v['ssim']:.3f} ({v['still']:.3f} / {v['moving']:.3f}) | {v['ssim'] - c['ssim']:+.3f} | "
              f"{c['moving_fraction']:.2f} |")


if __name__ == "__main__":
    main()
