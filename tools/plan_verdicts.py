"""Why are the video plans not aligned? The judge's verdict and reason for each cached plan.

    python tools/plan_verdicts.py [--ae data_samples/checkpoints/vdm_autoencoder/checkpoint.pt]
                                  [--cache runs/vdm/plan_latents.pt] [--png results/plan_last_frames.png]
                                  [--png-scenes 8]

Reads the plans `tools/decoder_swap.py` caches (stage 0, V and V+L on the first in-distribution
test scenes), decodes them with the shipped autoencoder, and prints, per scene, the judge's
verdict on the expert's own clip and on each variant's plan, with the rule that failed. A tally of
the failed rules follows, and a picture: for each scene, the first frame, the expert's last frame
and each variant's last frame (the judge reads only the first and last frames).
"""
from __future__ import annotations

import argparse
from collections import Counter
from pathlib import Path

import numpy as np
import torch


def rule_of(failure: str) -> str:
    """A failure sentence without its numbers and block indices, so that equal rules count together."""
    words = failure.split(" (")[0].split()
    return " ".join("N" if any(c.isdigit() for c in w) else w for w in words)


def main() -> None:
    from ttlib import config
    from ttlib.bench.vdm import record_scenes
    from ttlib.eval.alignment import intent_of, judge, subsample
    from ttlib.vdm.frames import to_uint8
    from ttlib.vdm.sampling import checkpoint_path
    from ttlib.vdm.training import load_autoencoder

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--ae", default=str(checkpoint_path("vdm_autoencoder")))
    ap.add_argument("--cache", default=str(config.RUNS / "vdm" / "plan_latents.pt"))
    ap.add_argument("--png", default="")
    ap.add_argument("--png-scenes", type=int, default=8, help="scenes (rows) in the picture")
    args = ap.parse_args()
    if not Path(args.cache).exists():
        raise SystemExit(f"{args.cache} is not there: run tools/decoder_swap.py first (it makes the plans)")
    cached = torch.load(args.cache)
    seeds = cached["seeds"]
    eps, failed = record_scenes(seeds, False, progress=False)
    if failed:
        raise SystemExit(f"scenes {failed} could not be recorded")
    T = config.profile_dict()["vdm"]["frames"]
    ae = load_autoencoder(args.ae)
    videos = {"expert": np.stack([subsample(e.frames, T) for e in eps])}   # (N, T, H, W, 3)
    for k, z in cached["latents"].items():
        with torch.no_grad():
            v = to_uint8(ae.decode(z)).permute(0, 1, 3, 4, 2).numpy()       # (N, T, H, W, 3)
        v[:, 0] = videos["expert"][:, 0]                                   # generate() keeps frame 0
        videos[k] = v
    tally = {k: Counter() for k in videos}
    for i, ep in enumerate(eps):
        intent = intent_of(ep)
        print(f"seed {seeds[i]}: {ep.prompt!r}")
        for k, v in videos.items():
            verdict = judge(v[i], intent)
            for r in (["aligned"] if verdict.aligned else sorted({rule_of(f) for f in verdict.failures})):
                tally[k][r] += 1
            print(f"  {k:>7}: {verdict.reason}")
    print("\nverdicts per variant (a plan can break several rules):")
    for k, c in tally.items():
        print(f"  {k:>7}: " + "; ".join(f"{n} x {r}" for r, n in c.most_common()))
    if args.png:
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
        cols = ["first frame"] + list(videos)
        n = min(args.png_scenes, len(eps))
        fig, axes = plt.subplots(n, len(cols), figsize=(1.6 * len(cols), 1.1 * n), squeeze=False)
        for i in range(n):
            imgs = [videos["expert"][i, 0]] + [videos[k][i, -1] for k in videos]
            for j, im in enumerate(imgs):
                axes[i, j].imshow(im)
                axes[i, j].set_xticks([]), axes[i, j].set_yticks([])
                if i == 0:
                    axes[i, j].set_title(cols[j] if j == 0 else f"{cols[j]} (last)", fontsize=7)
        fig.tight_layout()
        fig.savefig(args.png, dpi=90)
        print(f"wrote {args.png}")


if __name__ == "__main__":
    main()
