"""Does clamping the normalised pose inputs help beyond the hold? (session 10, a one-off check)

    python tools/pose_clamp_check.py CKPT A:B K      # validation seeds A:B, clamp to +-K std

Runs the oracle-plan rollout on validation scenes with every normalised pose input clamped to
[-K, K] (on top of the pose normaliser's hold) and prints the failure-mode counts. Session 10, the
shipped DiVA, K = 4: 45 + 39 of 100 placed, against 45 + 38 with the hold alone: no change worth
a setting, so nothing of it is in ttlib.
"""
import collections
import sys
import time

import torch

from ttlib import config
from ttlib.eval.failures import failure_mode
from ttlib.eval.rollout import make_runner, make_world, rollout_episode

if __name__ == "__main__":
    torch.set_num_threads(1)
    ckpt, seeds, k = sys.argv[1], config.parse_seeds(sys.argv[2]), float(sys.argv[3])
    lo, hi = config.seed_range("val")
    if seeds.start < lo or seeds.stop > hi:
        raise SystemExit(f"seeds must lie in the validation range {lo}:{hi}, got {sys.argv[2]}")
    runner = make_runner("diva-oracle", ckpt)
    pn = runner.model.pose_norm
    plain = pn.normalize
    pn.normalize = lambda x: plain(x).clamp(-k, k)
    world, counts, t0 = make_world(), collections.Counter(), time.perf_counter()
    for s in seeds:
        counts[failure_mode(rollout_episode(runner, s, ood=False, world=world))] += 1
    print(ckpt, sys.argv[2], "clamp", k, dict(counts), f"{time.perf_counter() - t0:.0f} s", flush=True)
