"""Time one V+L plan (25 Heun steps with guidance) of the shipped video model on an idle machine.

    TT_PROFILE=laptop python tools/plan_time.py [--threads 2] [--steps 25]

Measured: 15 Heun steps gave the same judge's verdict as 25 on all 32 validation scenes,
at about 0.6 of the time (29 network evaluations
against 49).

`bench vdm` times plans too, under whatever load and OMP_NUM_THREADS it runs with; this is the
figure for the issue's target (one plan within 5 s on 2 cores).
"""
import argparse
import time

import numpy as np
import torch

from ttlib.bench import warn_if_busy
from ttlib.data import episodes
from ttlib.vdm.sampling import generate

ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
ap.add_argument("--threads", type=int, default=2)
ap.add_argument("--plans", type=int, default=3)
ap.add_argument("--steps", type=int, default=25, help="Heun steps (the issue's target is set at 25)")
args = ap.parse_args()
torch.set_num_threads(args.threads)
warn_if_busy("plan_time")
ep = episodes.load_folder(episodes.sample_episodes_dir(), ood=False, limit=1)[0]
generate(ep.frames[0], ep.prompt, steps=2)   # load the models once, warm up
ts = []
for s in range(args.plans):
    t0 = time.perf_counter()
    generate(ep.frames[0], ep.prompt, steps=args.steps, seed=s)
    ts.append(time.perf_counter() - t0)
print(f"one V+L plan ({args.steps} Heun steps, guidance), {args.threads} threads: "
      f"{[round(t, 2) for t in ts]} s, median {np.median(ts):.2f} s")
