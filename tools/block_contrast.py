"""How faint is each block colour against the table, in the autoencoder's latent space? (Grey lies about
half as far from the table as the other colours: why the laptop recipe has its faint-blocks phase.)

    python tools/block_contrast.py [--episodes 300] [--data train]

For the first frames of the first N episodes: each block's contrast (``ttlib.vdm.model.block_contrasts``:
how far its latent lies from the table's) and the factor ``contrast_emphasis`` gives its weight,
averaged per colour. A block drawn wrong costs the diffusion loss about its contrast squared.
"""
from __future__ import annotations

import argparse
from collections import defaultdict

import numpy as np
import torch


def main() -> None:
    from ttlib import config
    from ttlib.data.episodes import load_folder
    from ttlib.vdm.clips import block_tracks
    from ttlib.vdm.frames import frames_to_tensor
    from ttlib.vdm.model import block_contrasts, contrast_emphasis
    from ttlib.vdm.sampling import default_autoencoder

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--episodes", type=int, default=300)
    ap.add_argument("--data", default="train", help="an episode folder under runs/data")
    args = ap.parse_args()
    torch.set_num_threads(2)
    ae = default_autoencoder()
    eps = load_folder(config.RUNS / "data" / args.data, limit=args.episodes, ood=False)
    contrast, factor = defaultdict(list), defaultdict(list)
    for e in eps:
        with torch.no_grad():
            z = ae.encode(frames_to_tensor(np.asarray(e.frames[:1])))
        starts = block_tracks(e)[0][None].float()
        hw = tuple(np.asarray(e.frames[0]).shape[:2])
        for block, c, f in zip(e.scene["blocks"], block_contrasts(z, starts, hw)[0],
                               contrast_emphasis(z, starts, hw)[0]):
            contrast[block["colour"]].append(float(c))
            factor[block["colour"]].append(float(f))
    print(f"runs/data/{args.data}: the first frames of {len(eps)} episodes")
    print("| colour | blocks | contrast | factor (mean) | factor (max) |")
    print("|---|---|---|---|---|")
    for colour in sorted(contrast, key=lambda c: np.mean(contrast[c])):
        print(f"| {colour} | {len(contrast[colour])} | {np.mean(contrast[colour]):.2f} | "
              f"{np.mean(factor[colour]):.2f} | {np.max(factor[colour]):.2f} |")


if __name__ == "__main__":
    main()
