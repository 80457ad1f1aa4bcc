"""DiVA's three training phases (the laptop profile's recipe, as `reproduce --stages train_diva`
runs them) into a run folder of its own, with model settings changed, e.g. the velocity input.

    python tools/diva_recipe_run.py --root runs/policy_session8_velocity --velocity-state \
        [--steps 2000,1000,2500] [--threads 2]        # rerun the same command to resume

Phases land in ROOT/diva, ROOT/diva_finetune, ROOT/diva_recover; nothing is shipped. Then
`python tools/select_policy.py ROOT/diva_recover/checkpoint.pt --seeds 1000030:1000130` measures it
on the validation seeds against the shipped DiVA, and `python tools/input_shuffle.py` says which
inputs it uses.
"""
import argparse
from pathlib import Path

import torch

from ttlib import config
from ttlib.policy.training import train_policy

if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--root", required=True, help="the folder the three run folders go into")
    ap.add_argument("--velocity-state", action="store_true", help="PolicyConfig.velocity_state")
    ap.add_argument("--velocity-noise", type=float, default=0.0, help="PolicyConfig.velocity_noise (m)")
    ap.add_argument("--no-gripper-state", action="store_true", help="PolicyConfig.gripper_state off")
    ap.add_argument("--steps", default="", help="phase steps A,B,C (default: the profile's)")
    ap.add_argument("--threads", type=int, default=2)
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    p = config.profile_dict()["policy"]
    steps = [int(s) for s in args.steps.split(",")] if args.steps else [
        p["steps"], p["finetune"]["steps"], p["recover"]["steps"]]
    over = {"velocity_state": args.velocity_state}
    if args.velocity_noise:
        over["velocity_noise"] = args.velocity_noise
    if args.no_gripper_state:
        over["gripper_state"] = False
    root, train = Path(args.root), config.RUNS / "data" / "train"
    res = train_policy("diva", train, steps=steps[0], run_dir=root / "diva", progress=False, **over)
    wall = res.wall_time_s
    res = train_policy("diva", train, run_dir=root / "diva_finetune", init=res.checkpoint,
                       phase={**p["finetune"], "steps": steps[1]}, progress=False, **over)
    wall += res.wall_time_s
    rec = {k: v for k, v in p["recover"].items() if k != "data"}
    res = train_policy("diva", [config.RUNS / "data" / d for d in p["recover"]["data"]],
                       run_dir=root / "diva_recover", init=res.checkpoint,
                       phase={**rec, "steps": steps[2]}, progress=False, **over)
    wall += res.wall_time_s
    print("done", wall, sum(res.losses[-100:]) / 100)
