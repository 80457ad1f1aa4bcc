"""Does a DiVA turn the gripper to a cube's yaw? Its predicted turn against the demonstrated one (session 13).

    python tools/yaw_probe.py CKPT [--data train] [--episodes 100] [--threads 2]

The expert turns the gripper to a cube's yaw (modulo 90 degrees) in the first ~3 steps of the
approach, so only the chunks that start in an episode's first 12 steps hold a turn. On those chunks
of demonstrations under runs/data/FOLDER (the goal frames evenly spaced, as in a rollout), this
prints the demonstrated turn (the chunk's summed dyaw) against the predicted one: their mean size
on chunks that turn by more than 0.1 rad, their correlation and the slope of predicted on
demonstrated (1: the policy turns as the expert does; 0: it never turns).
"""
from __future__ import annotations

import argparse

import numpy as np
import torch


def main() -> None:
    from ttlib import config
    from ttlib.policy.training import dataset_for, load_policy

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("checkpoint")
    ap.add_argument("--data", default="train", help="a folder under runs/data")
    ap.add_argument("--episodes", type=int, default=100)
    ap.add_argument("--threads", type=int, default=2)
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    model = load_policy(args.checkpoint).eval()
    ds = dataset_for(model.config, config.RUNS / "data" / args.data, temporal_noise=False,
                     limit=args.episodes)
    idx = [i for i, (_, t) in enumerate(ds.index) if t < 12]
    shown, predicted = [], []
    with torch.no_grad():
        for j in range(0, len(idx), 64):
            items = [ds.item(i) for i in idx[j:j + 64]]
            batch = {k: torch.stack([it[k] for it in items]) for k in items[0]}
            pred = model.action_norm.unnormalize(model.forward_batch(batch))
            shown.append(batch["actions"][..., 5].sum(1))
            predicted.append(pred[..., 5].sum(1))
    y, p = torch.cat(shown).numpy(), torch.cat(predicted).numpy()
    turns = np.abs(y) > 0.1
    print(f"{args.checkpoint} on {len(y)} approach chunks of runs/data/{args.data} "
          f"({turns.sum()} turn by more than 0.1 rad): demonstrated |turn| {np.abs(y[turns]).mean():.3f} rad, "
          f"predicted {np.abs(p[turns]).mean():.3f}; correlation {np.corrcoef(y, p)[0, 1]:.3f}, "
          f"slope {np.polyfit(y, p, 1)[0]:.3f}")


if __name__ == "__main__":
    main()
