"""One DiVA chunk query, timed in closed loop: the shipped checkpoint on 6 in-distribution test
scenes (the first a warm-up), policy time over queries (session 9).

    python tools/chunk_time.py
"""
import math

import torch

from ttlib import config
from ttlib.eval.rollout import make_runner, rollout_episode

if __name__ == "__main__":
    torch.set_num_threads(2)
    runner = make_runner("diva-oracle", checkpoint=config.DATA_SAMPLES / "checkpoints" / "diva" / "checkpoint.pt")
    first = config.seed_range("test")[0]
    seconds = queries = 0
    for i in range(6):
        r = rollout_episode(runner, first + i, ood=False)
        if i:                                   # the first episode warms up the kernels
            seconds += r["policy_seconds"]
            queries += math.ceil(r["steps"] / runner.config.chunk)   # one query per executed chunk
    print(f"{1000 * seconds / queries:.1f} ms per chunk query over {queries} queries "
          "(5 episodes after a warm-up)")
