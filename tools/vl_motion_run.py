"""The fair test of the motion-weighted loss: V+L trained from the shipped stage 0 exactly as
`reproduce --stages train_vdm_VL` does (the profile's stage1, then stage1_long), with every step's
loss weighted by `ttlib.vdm.model.motion_weights` (session 7).

    python tools/vl_motion_run.py [--motion-weight 4] [--threads 2]   # rerun the same command to resume

Run folders: runs/vdm/vdm_VL_from_stage0_motionW and ..._long. Nothing is shipped. Then
`python tools/prompt_grounding.py --vl runs/vdm/vdm_VL_from_stage0_motion4_long/checkpoint.pt` against the
shipped V+L (0.22, chance 0.25), which had the same steps without the weighting.
"""
import argparse

import torch

from ttlib import config
from ttlib.vdm.sampling import checkpoint_path
from ttlib.vdm.training import load_autoencoder, train_video_stage

if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--motion-weight", type=float, default=4.0)
    ap.add_argument("--threads", type=int, default=2)
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    v = config.profile_dict()["vdm"]
    ae = load_autoencoder(checkpoint_path("vdm_autoencoder"))
    name = f"vdm_VL_from_stage0_motion{args.motion_weight:g}"
    data = config.RUNS / "data" / "train"
    first = train_video_stage("stage1", data, ae, mode="VL", init=checkpoint_path("vdm_stage0"),
                              run_dir=config.RUNS / "vdm" / name, progress=False,
                              settings={"motion_weight": args.motion_weight})
    longer = {k: x for k, x in v["stage1_long"].items() if k != "modes"}
    res = train_video_stage("stage1", data, ae, mode="VL", init=first.checkpoint,
                            run_dir=config.RUNS / "vdm" / f"{name}_long", progress=False,
                            settings={**longer, "motion_weight": args.motion_weight})
    print("done", first.wall_time_s + res.wall_time_s, sum(res.losses[-100:]) / 100)
