"""One DiVA chunk query, timed in closed loop: the shipped checkpoint on 6 in-distribution test
scenes (the first a warm-up), policy time over queries (session 9).

    python tools/chunk_time.py
"""
import math, torch
torch.set_num_threads(2)
from ttlib import config
from ttlib.eval.rollout import make_runner, rollout_episode
runner = make_runner("diva-oracle", checkpoint=config.DATA_SAMPLES / "checkpoints" / "diva" / "checkpoint.pt")
tot_s = tot_q = 0
for i in range(6):
    r = rollout_episode(runner, 2000000 + i, ood=False)
    q = math.ceil(r["steps"] / 10)
    if i: tot_s += r["policy_seconds"]; tot_q += q
print(f"{1000 * tot_s / tot_q:.1f} ms per chunk query over {tot_q} queries (5 episodes after a warm-up)")
