"""A V+L video model trained from the shipped stage 0 the way `reproduce --stages train_vdm_VL`
does (the profile's stage1, then stage1_long), with one or more things changed (session 8):

    python tools/vl_variant_run.py --name NAME [--pooled-context] [--cross-level0] [--data train,train_second]
                                   [--steps 600,6000] [--motion-weight W] [--threads 2]
                                   # rerun the same command to resume

--pooled-context: UNetConfig.pooled_context (the prompt added to the time embedding as well);
--cross-level0: cross-attention-only layers at the full latent resolution (UNetConfig attention
("cross", True, True), session 9: where a block is still ~2 x 2 pixels of its own colour);
--data: episode folders under runs/data (train_second: each training scene's second task, so
every first frame comes with two prompts). Run folders runs/vdm/NAME and NAME_long; nothing is
shipped. Then `python tools/prompt_grounding.py --vl runs/vdm/NAME_long/checkpoint.pt` and
`python tools/prompt_loss_gap.py runs/vdm/NAME_long/checkpoint.pt` against the shipped V+L.
"""
import argparse

import torch

from ttlib import config
from ttlib.data.episodes import load_folder
from ttlib.vdm.sampling import checkpoint_path
from ttlib.vdm.training import load_autoencoder, train_video_stage

if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--name", required=True)
    ap.add_argument("--pooled-context", action="store_true")
    ap.add_argument("--cross-level0", action="store_true")
    ap.add_argument("--data", default="train")
    ap.add_argument("--steps", default="", help="stage1,stage1_long steps (default: the profile's)")
    ap.add_argument("--motion-weight", type=float, default=0.0)
    ap.add_argument("--threads", type=int, default=2)
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    v = config.profile_dict()["vdm"]
    steps = ([int(s) for s in args.steps.split(",")] if args.steps
             else [v["stage1"]["steps"], v["stage1_long"]["steps"]])
    ae = load_autoencoder(checkpoint_path("vdm_autoencoder"))
    episodes = [ep for name in args.data.split(",")
                for ep in load_folder(config.RUNS / "data" / name, ood=False)]
    unet = {}
    if args.pooled_context:
        unet["pooled_context"] = True
    if args.cross_level0:
        unet["attention"] = ["cross"] + list(v["unet"]["attention"][1:])
    unet = unet or None
    extra = {"motion_weight": args.motion_weight} if args.motion_weight else {}
    first = train_video_stage("stage1", episodes, ae, mode="VL", init=checkpoint_path("vdm_stage0"),
                              run_dir=config.RUNS / "vdm" / args.name, progress=False, unet=unet,
                              settings={"steps": steps[0], **extra})
    longer = {k: x for k, x in v["stage1_long"].items() if k != "modes"}
    res = train_video_stage("stage1", episodes, ae, mode="VL", init=first.checkpoint,
                            run_dir=config.RUNS / "vdm" / f"{args.name}_long", progress=False, unet=unet,
                            settings={**longer, "steps": steps[1], **extra})
    print("done", first.wall_time_s + res.wall_time_s, sum(res.losses[-100:]) / 100)
