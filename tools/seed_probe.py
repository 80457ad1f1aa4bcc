"""Is a misaligned plan the scene's fault or the seed's? (session 26)

    python tools/seed_probe.py [--split val] [--skip 344] [--episodes 32] [--seeds 3]

For each scene, K plans from the shipped V+L (regular prompt, `generate`'s defaults) with sampler
seeds scene_seed + j * 7919, j = 0..K-1 (j = 0 is the seed every other tool and the bench use), each
judged. Printed: the aligned rate of each seed, how many scenes align on none / some / all of their K
plans, and the rate if one of the K could be picked by an oracle (an upper bound on what choosing
among plans, e.g. by a learned check, could win). Session 26 found the SSIM lost against copying
concentrated in the misaligned plans, so this asks where the next gain in alignment could come from.
"""
from __future__ import annotations

import argparse

import numpy as np
import torch

SEED_STRIDE = 7919


def main() -> None:
    from plan_quality import scene_seeds

    from ttlib.bench.vdm import record_scenes
    from ttlib.eval.alignment import intent_of, judge
    from ttlib.eval.rates import rate_with_interval
    from ttlib.vdm.sampling import default_autoencoder, default_model, generate

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--split", default="val", choices=("val", "test", "train"))
    ap.add_argument("--skip", type=int, default=344)
    ap.add_argument("--episodes", type=int, default=32)
    ap.add_argument("--seeds", type=int, default=3, help="plans per scene (K)")
    ap.add_argument("--threads", type=int, default=2)
    args = ap.parse_args()
    if args.skip < 0 or args.episodes < 1 or args.seeds < 1:
        ap.error("--skip must be at least 0, --episodes and --seeds at least 1")
    torch.set_num_threads(args.threads)
    model, ae = default_model("vdm_VL"), default_autoencoder()
    seeds = scene_seeds(args.split, args.episodes, args.skip)
    eps, _ = record_scenes(seeds, False, progress=False)
    aligned = np.zeros((len(eps), args.seeds), dtype=bool)
    for i, e in enumerate(eps):
        for j in range(args.seeds):
            plan = generate(e.frames[0], e.prompt, seed=int(e.seed) + j * SEED_STRIDE, model=model, autoencoder=ae)
            aligned[i, j] = judge(plan, intent_of(e)).aligned
        print(f"  seed {e.seed} {e.prompt!r}: " + " ".join("A" if a else "." for a in aligned[i]), flush=True)
    n = len(eps)
    print(f"shipped V+L: {n} {args.split} scenes (seeds {seeds[0]}-{seeds[-1]}), {args.seeds} plans each")
    for j in range(args.seeds):
        print(f"sampler seed scene + {j * SEED_STRIDE}: aligned {rate_with_interval(int(aligned[:, j].sum()), n)}")
    k = aligned.sum(1)
    print(f"scenes aligned on none of their plans: {int((k == 0).sum())}, on some: "
          f"{int(((k > 0) & (k < args.seeds)).sum())}, on all: {int((k == args.seeds).sum())}")
    print(f"any of the {args.seeds} aligned (an oracle's pick): {rate_with_interval(int((k > 0).sum()), n)}")


if __name__ == "__main__":
    main()
