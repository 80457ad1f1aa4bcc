"""DiVA trained in one phase from scratch, on the clean and the perturbed demonstrations together,
with the pose floor and the constant action dimensions left out of the loss from the first step
(session 5). The shipped DiVA (session 3) had three phases: clean demos, clean again at twice the
batch, then clean + perturbed; it was trained before the pose floor existed.

    python tools/diva_fresh_run.py [--steps N] [--threads T]     # rerun the same command to resume

The run goes to runs/policy/diva_fresh (a checkpoint every 250 steps). Choose among its
checkpoints in closed loop with tools/select_policy.py on >= 100 validation scenes.
"""
import argparse

import torch

from ttlib import config
from ttlib.policy.training import train_policy

# What phase 3 used (lr 2e-4 at batch 32 with a cosine decay), at phase 1's peak rate, with an EMA
FRESH = {"batch_size": 32, "samples_per_plan": 8, "lr": 3e-4, "schedule": "cosine",
         "warmup_steps": 200, "ema_decay": 0.999}

if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=5500)
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--run", default="diva_fresh")
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    res = train_policy("diva", [config.RUNS / "data" / "train", config.RUNS / "data" / "perturbed"],
                       run_dir=config.RUNS / "policy" / args.run, phase={**FRESH, "steps": args.steps},
                       progress=False)
    print("done", res.wall_time_s, sum(res.losses[-100:]) / 100)
