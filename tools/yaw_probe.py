"""Does a DiVA turn the gripper as the expert does? Its predicted turns against the demonstrated ones (session 13).

    python tools/yaw_probe.py CKPT [--data train] [--episodes 100] [--threads 2] [--out FILE]

The expert turns the gripper twice an episode: to a cube's yaw (modulo 90 degrees) in the first ~3
steps of the approach, and back to yaw 0 on its way home. On the chunks of demonstrations under
runs/data/FOLDER that hold a turn (some |dyaw| > 0.05 rad; goal frames evenly spaced, as in a
rollout), this prints the demonstrated turn (the chunk's summed dyaw) against the predicted one:
their mean size and correlation, for the chunks that start in the first 12 steps (the turn to the
cube: what a grasp needs) and for the later ones (the turn back home: the pose alone tells it).
A policy that never turns predicts ~0 for both.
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
    ap.add_argument("--out", default=None, help="append the lines to this file")
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    model = load_policy(args.checkpoint).eval()
    ds = dataset_for(model.config, config.RUNS / "data" / args.data, temporal_noise=False,
                     limit=args.episodes)
    k = model.config.chunk
    idx = [i for i, (e, t) in enumerate(ds.index) if bool((ds.actions[e][t:t + k, 5].abs() > 0.05).any())]
    shown, predicted = [], []
    with torch.no_grad():
        for j in range(0, len(idx), 64):
            items = [ds.item(i) for i in idx[j:j + 64]]
            batch = {key: torch.stack([it[key] for it in items]) for key in items[0]}
            pred = model.action_norm.unnormalize(model.forward_batch(batch))
            shown.append(batch["actions"][..., 5].sum(1))
            predicted.append(pred[..., 5].sum(1))
    y, p = torch.cat(shown).numpy(), torch.cat(predicted).numpy()
    starts = np.array([ds.index[i][1] for i in idx])
    lines = [f"{args.checkpoint} on runs/data/{args.data} ({args.episodes} episodes), chunks that turn:"]
    for name, sel in (("to the cube (start in the first 12 steps)", starts < 12),
                      ("back home (later)", starts >= 12)):
        lines.append(f"  {name}: {sel.sum()} chunks, demonstrated |turn| {np.abs(y[sel]).mean():.3f} rad, "
                     f"predicted {np.abs(p[sel]).mean():.3f}, correlation {np.corrcoef(y[sel], p[sel])[0, 1]:.2f}")
    text = "\n".join(lines)
    print(text)
    if args.out:
        with open(args.out, "a") as f:
            f.write(text + "\n")


if __name__ == "__main__":
    main()
