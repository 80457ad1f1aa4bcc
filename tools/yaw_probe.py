"""Does a DiVA turn the gripper as the expert does? Its predicted turns against the demonstrated ones.

    python tools/yaw_probe.py CKPT [--data train] [--episodes 100] [--threads 2] [--out FILE]

The expert turns the gripper twice an episode: to a cube's yaw (modulo 90 degrees) in the first ~3
steps of the approach, and back to yaw 0 on its way home. On the chunks of demonstrations under
runs/data/FOLDER that hold a turn (some |dyaw| > 0.05 rad; goal frames evenly spaced, as in a
rollout), this prints the demonstrated turn (the chunk's summed dyaw) against the predicted one:
their mean size and correlation, for the chunks that start in the first 12 steps (the turn to the
cube: what a grasp needs) and for the later ones (the turn back home: the pose alone tells it).
A policy that never turns predicts ~0 for both.

For a DiVA with a grasp-yaw head it also prints the head's grasp yaw at each
demonstration's first step (what yaw_control "head" turns to) against the hand's yaw when the
expert's fingers first closed: the mean error in degrees (modulo 90) and the share within 5 and 10
degrees, over the demonstrations that turn more than 5 degrees (the cubes) and over the rest.
Record held-out demonstrations for it with, e.g.,
``python -m ttlib data record --episodes 100 --seeds 1000030:1000130 --out runs/data/val_probe``.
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
    if getattr(model.config, "grasp_yaw_head", False):
        lines += head_lines(model, ds)
    text = "\n".join(lines)
    print(text)
    if args.out:
        with open(args.out, "a") as f:
            f.write(text + "\n")


def head_lines(model, ds) -> list[str]:
    """The grasp-yaw head at each demonstration's first step against its label (ttlib.policy.dataset)."""
    ds.grasp_yaw_labels = True
    starts = [i for i, (e, t) in enumerate(ds.index) if t == 0]
    truth, guess = [], []
    with torch.no_grad():
        for j in range(0, len(starts), 64):
            items = [ds.item(i) for i in starts[j:j + 64]]
            batch = {key: torch.stack([it[key] for it in items]) for key in items[0]}
            model.forward_batch(batch)
            keep = batch["grasp_yaw_mask"]
            c, s = batch["grasp_yaw"][keep].unbind(-1)
            truth.append(torch.atan2(s, c) / 4)
            guess.append(model.predicted_grasp_yaw()[keep])
    y, p = torch.cat(truth).numpy(), torch.cat(guess).numpy()
    err = np.degrees(np.abs((p - y + np.pi / 4) % (np.pi / 2) - np.pi / 4))   # modulo 90 degrees
    out = [f"  grasp-yaw head at each demonstration's first step ({len(y)} demonstrations):"]
    for name, sel in (("turning > 5 degrees (cubes)", np.degrees(np.abs(y)) > 5),
                      ("the rest (cylinders, square cubes)", np.degrees(np.abs(y)) <= 5)):
        if sel.any():
            out.append(f"    {name}: {sel.sum()}, mean |error| {err[sel].mean():.1f} deg, within 5 deg "
                       f"{(err[sel] < 5).mean():.2f}, within 10 deg {(err[sel] < 10).mean():.2f} "
                       f"(predicting 0: mean {np.degrees(np.abs(y[sel])).mean():.1f} deg)")
    return out


if __name__ == "__main__":
    main()
