"""Does the fingers' opening help DiVA? Phase 1 again with ``gripper_state=True``, paired with the
run in runs/policy/diva (same seed, data, batches and settings; only the pose input differs).

    python tools/gripper_probe.py [--steps 750] [--against runs/policy/diva/checkpoint.pt]

Phase 1's schedule is constant, so the first N steps of a longer run are the same as a run of N
steps. Prints the mean training loss of both runs over windows of steps, and each run's L1 per
action dimension on 512 samples of held-out demonstrations (seeds the training never saw).
"""
from __future__ import annotations

import argparse

import numpy as np
import torch


def per_dimension_l1(model, episodes, batches: int = 16, batch_size: int = 32) -> np.ndarray:
    """Mean |error| of each normalised action dimension, over random samples of ``episodes``."""
    from ttlib.policy.training import dataset_for

    ds = dataset_for(model.config, episodes, temporal_noise=False)
    g = torch.Generator().manual_seed(0)
    total, count = torch.zeros(model.config.action_dim), 0.0
    model.eval()
    with torch.no_grad():
        for _ in range(batches):
            b = ds.sample(batch_size, g)
            err = (model(*model.batch_inputs(b)).float() - model.action_norm.normalize(b["actions"].float())).abs()
            m = b["action_mask"].float()[..., None]
            total += (err * m).sum(dim=(0, 1))
            count += float(m.sum())
    return (total / count).numpy()


def main() -> None:
    from ttlib import config
    from ttlib.data.episodes import load_folder
    from ttlib.policy import load_policy, train_policy
    from ttlib.train import load_checkpoint

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--steps", type=int, default=750)
    ap.add_argument("--against", default=str(config.RUNS / "policy" / "diva" / "checkpoint.pt"))
    ap.add_argument("--heldout", default=str(config.RUNS / "data" / "perturbed"),
                    help="episodes for the per-dimension L1 (default: the perturbed demos, which phase 1 never sees)")
    args = ap.parse_args()
    old = load_checkpoint(args.against)
    res = train_policy("diva", config.RUNS / "data" / "train", steps=args.steps,
                       run_dir=config.RUNS / "policy" / "gripper_probe", gripper_state=True)
    new, ref = np.asarray(res.losses), np.asarray(old["losses"][:args.steps])
    w = max(1, args.steps // 6)
    print("steps        without  with the fingers' opening")
    for a in range(0, args.steps, w):
        print(f"{a:5d}-{a + w:5d}  {ref[a:a + w].mean():.3f}    {new[a:a + w].mean():.3f}")
    heldout = load_folder(args.heldout, limit=60, ood=False)
    before = load_policy(args.against)
    before_at = f"step {old['step']}"
    names = ["x", "y", "z", "roll", "pitch", "yaw", "gripper"]
    for label, model in ((f"without ({before_at})", before), (f"with (step {args.steps})", res.model)):
        l1 = per_dimension_l1(model, heldout)
        print(f"held-out L1 {label}: " + ", ".join(f"{n} {v:.3f}" for n, v in zip(names, l1)))


if __name__ == "__main__":
    main()
