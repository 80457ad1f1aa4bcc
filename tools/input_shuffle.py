"""Which input does a policy lean on? Its loss with one input shuffled across the batch.

    python tools/input_shuffle.py CKPT [CKPT ...] [--folder runs/data/train] [--batches 8]

For each checkpoint: the L1 loss on the same batches of training samples (goal frames evenly
spaced), plain and with the observation frame, the goal frames or the robot state of each sample
swapped with another sample's. An input whose shuffling leaves the loss where it was is one the
policy does not use. Session 7: the live frame was the least used input of every DiVA measured.
"""
from __future__ import annotations

import argparse

import torch


def shuffled_losses(model, dataset, batches: int = 8, batch_size: int = 32, seed: int = 0) -> dict:
    """Mean loss per variant: plain, and each input permuted across the batch."""
    from ttlib.policy.base import policy_loss

    g = torch.Generator().manual_seed(seed)
    out = {"plain": 0.0, "observation shuffled": 0.0, "goal frames shuffled": 0.0,
           "robot state shuffled": 0.0}
    model.eval()
    with torch.no_grad():
        for _ in range(batches):
            b = dataset.sample(batch_size, g)
            perm = torch.randperm(batch_size, generator=g)
            no_groups = {k: v for k, v in b.items() if k != "goal_group"}   # goals no longer shared
            out["plain"] += float(policy_loss(model, b)[0])
            out["observation shuffled"] += float(policy_loss(model, {**b, "obs_image": b["obs_image"][perm]})[0])
            out["goal frames shuffled"] += float(policy_loss(model, {**no_groups,
                                                                     "goal_frames": b["goal_frames"][perm]})[0])
            out["robot state shuffled"] += float(policy_loss(model, {**b, "ee_pose": b["ee_pose"][perm]})[0])
    return {k: v / batches for k, v in out.items()}


def main() -> None:
    from ttlib import config
    from ttlib.policy.training import dataset_for, load_policy

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("checkpoints", nargs="+")
    ap.add_argument("--folder", default=str(config.RUNS / "data" / "train"))
    ap.add_argument("--batches", type=int, default=8)
    args = ap.parse_args()
    for ckpt in args.checkpoints:
        model = load_policy(ckpt)
        if model.config.kind != "diva":
            raise SystemExit(f"{ckpt} holds a {model.config.kind} policy; this tool shuffles DiVA's inputs")
        ds = dataset_for(model.config, args.folder, temporal_noise=False, limit=100)
        res = shuffled_losses(model, ds, args.batches)
        print(f"{ckpt}: " + ", ".join(f"{k} {v:.3f}" for k, v in res.items()), flush=True)


if __name__ == "__main__":
    main()
