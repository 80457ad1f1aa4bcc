"""Choose between DiVA checkpoints by closed-loop success on *validation* scenes (never test ones).

    python tools/select_policy.py CKPT [CKPT ...] [--seeds 1000000:1000030]

Each checkpoint runs the oracle-plan rollout (ttlib.eval.rollout, the benchmark's rules) on the same
in-distribution validation seeds (config.seed_range("val")), one simulator, one thread. The paper
picks its checkpoint by the lowest validation L1; here the L1 has said little about closed-loop
success (notes/LOG.md), so the choice is made in closed loop, on scenes the
reported figures never use. Use 100 seeds or more: 30 could not tell two checkpoints
apart (2 against 3 placed) that 100 separated clearly (27 against 14).
"""
from __future__ import annotations

import argparse
import time

import torch


def main() -> None:
    from ttlib import config
    from ttlib.eval.rollout import make_runner, make_world, rollout_episode

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("checkpoints", nargs="+")
    ap.add_argument("--seeds", default="1000000:1000030", help="validation seeds A:B (default: the first 30)")
    args = ap.parse_args()
    try:
        seeds = config.parse_seeds(args.seeds, within="val")
    except ValueError as e:
        raise SystemExit(str(e)) from None
    torch.set_num_threads(1)
    world = make_world()
    for ckpt in args.checkpoints:
        runner, t0, rows = make_runner("diva-oracle", ckpt), time.perf_counter(), []
        for s in seeds:
            r = rollout_episode(runner, s, ood=False, world=world)
            rows.append((r["pick"], r["success"]))
        n = len(rows)
        print(f"{ckpt}: pick {sum(p for p, _ in rows)}/{n}, place {sum(q for _, q in rows)}/{n} "
              f"on validation seeds {args.seeds} ({time.perf_counter() - t0:.0f} s)", flush=True)


if __name__ == "__main__":
    main()
