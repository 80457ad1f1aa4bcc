"""A fourth DiVA phase on top of a finished one, or a run from scratch: the recover phase's data again, a lower
learning rate, and an average of the weights (EMA), to test whether more training still helps.

    python tools/diva_polish_run.py --init runs/policy_velnoise_full/diva_recover/checkpoint.pt \
        --run-dir runs/policy_velnoise_full/diva_polish [--steps 3500] [--lr 1e-4] [--ema 0.999] \
        [--data train,perturbed]      # rerun the same command to resume

--data: episode folders under runs/data (default: the recover phase's), e.g.
train_more (500 more clean demonstrations, seeds 500:2000) and perturbed_more (300 more perturbed
ones), 900 + 900 as the paper's 900 demonstrations. --start-samples,
--action-weights, --l2-weights, --action-frame and --warmup (the phase and model settings of the same
names); leaving out --init trains from scratch; --grasp-yaw-weight trains a grasp-yaw head (how the
shipped DiVA was trained: its provenance has the commands).

Measured: the recipe's length matters a great deal (2,000 + 1,000 + 2,500 steps:
12 / 100 placed on validation; 4,000 + 2,000 + 3,500: 75 / 100). The model settings come from the
profile (they must match the init's). Nothing is shipped; then `tools/select_policy.py` chooses in closed loop.
"""
import argparse
from pathlib import Path

import torch

from ttlib import config
from ttlib.policy.training import train_policy

if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--init", default=None, help="the finished phase to start from (default: from scratch)")
    ap.add_argument("--run-dir", required=True)
    ap.add_argument("--steps", type=int, default=3500)
    ap.add_argument("--lr", type=float, default=1e-4)
    ap.add_argument("--ema", type=float, default=0.999, help="EMA decay (0: none)")
    ap.add_argument("--data", default="", help="folders under runs/data, comma-separated")
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--start-samples", default="", help="n,w: n of each plan's timesteps from its first w steps")
    ap.add_argument("--action-weights", default="", help="7 comma-separated weights of the L1 loss")
    ap.add_argument("--l2-weights", default="", help="7 comma-separated weights of an added squared error")
    ap.add_argument("--action-frame", default=None, choices=("hand", "start"),
                    help="the frame of the predicted translations (ttlib.policy.action_frame)")
    ap.add_argument("--grasp-yaw-weight", type=float, default=0.0,
                    help="> 0: a DiVA with a grasp-yaw head (PolicyConfig.grasp_yaw_head), its squared error at this weight")
    ap.add_argument("--warmup", type=int, default=None, help="warm-up steps (default: the recover phase's)")
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    rec = config.profile_dict()["policy"]["recover"]
    phase = {**{k: v for k, v in rec.items() if k != "data"}, "steps": args.steps, "lr": args.lr}
    if args.start_samples:
        phase["start_samples"] = tuple(int(v) for v in args.start_samples.split(","))
    if args.action_weights:
        phase["action_weights"] = tuple(float(v) for v in args.action_weights.split(","))
    if args.l2_weights:
        phase["l2_weights"] = tuple(float(v) for v in args.l2_weights.split(","))
    overrides = {"action_frame": args.action_frame} if args.action_frame else {}
    if args.grasp_yaw_weight:
        phase["grasp_yaw_weight"] = args.grasp_yaw_weight
        overrides["grasp_yaw_head"] = True
    if args.warmup is not None:
        phase["warmup_steps"] = args.warmup
    if args.ema:
        phase["ema_decay"] = args.ema
    data = args.data.split(",") if args.data else rec["data"]
    res = train_policy("diva", [config.RUNS / "data" / d for d in data], run_dir=Path(args.run_dir),
                       init=args.init, phase=phase, progress=False, **overrides)
    print("done", res.wall_time_s, sum(res.losses[-100:]) / 100)
