"""Go on training the shipped V+L video model for more steps from its EMA weights, into
runs/vdm/vdm_VL_more: one leg, the way each leg of the laptop recipe (ttlib.config,
vdm.stage1_locate) was trained and then shipped with tools/ship_vl_leg.py.

    python tools/vl_continue_run.py [--steps N] [--threads T] [--motion-weight W] [--run-name NAME]
                                    [--data train,train_second] [--locator-weight W]
                                    # rerun the same command to resume

--motion-weight W weights each latent cell of the loss by how much it changes from the first frame
(`ttlib.vdm.model.motion_weights`); `tools/prompt_grounding.py --vl RUN/checkpoint.pt`
then says whether the model moves the block its prompt names. Compare with a run of the same
steps without it (W = 0), not with the shipped model, which has had fewer steps.

--locator-weight W adds the locator head (`ttlib.vdm.locator`: point at the named block
in the first frame and at its goal in the last) and W times its loss; `tools/locator_probe.py
RUN/checkpoint.pt` measures how well it points.

--block-weight S weights the diffusion loss on the named block's cells, where it is in each frame
and where it started (`ttlib.vdm.model.block_weights`); with --block-weight-all on every
block of the scene. The recipe's loss-weights phase: --motion-weight 4 --block-weight 8 (then
16) --block-weight-all. --block-contrast scales each block's weight by how faint it is
against the table (`ttlib.vdm.model.contrast_emphasis`: a grey block about 2.6 times);
--faint-oversample P draws the clips whose named block is faint more often (that factor to the P).
--twin-oversample F draws the clips whose named block has a colour twin F times as often (with
--data ...,train_twin, the twin tasks of `ttlib.sim.tasks.twin_task_spec`).

`bench vdm` reads data_samples/checkpoints, so to measure it against the shipped one:
clone the repo, `ttlib.reproduce.export_checkpoint` this run's checkpoint.pt over the clone's
data_samples/checkpoints/vdm_VL/checkpoint.pt, and run `python -m ttlib bench vdm --episodes 8`
in both.
"""
import argparse

import torch

from ttlib import config
from ttlib.data.episodes import load_folder
from ttlib.vdm.sampling import checkpoint_path
from ttlib.vdm.training import load_autoencoder, train_video_stage

# stage1_long's settings at half its peak rate: the weights are already far along
MORE = {"lr": 1e-4, "warmup_steps": 100, "ema_decay": 0.999, "schedule": "cosine", "ckpt_every": 250}

if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=5000)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--motion-weight", type=float, default=0.0)
    ap.add_argument("--locator-weight", type=float, default=0.0)
    ap.add_argument("--locator-clips", type=int, default=0,
                    help="extra high-noise clips a step for the locator alone (ttlib.vdm.model.video_loss)")
    ap.add_argument("--locator-diffuse", action="store_true",
                    help="the locator's clips count in the diffusion loss too")
    ap.add_argument("--track-weight", type=float, default=0.0,
                    help="the track's loss: the pick map on every frame (ttlib.vdm.locator)")
    ap.add_argument("--block-weight", type=float, default=0.0,
                    help="weight the diffusion loss on the named block's cells "
                         "(ttlib.vdm.model.block_weights)")
    ap.add_argument("--block-weight-all", action="store_true",
                    help="the block weights on every block of the scene, not only the named one")
    ap.add_argument("--block-contrast", action="store_true",
                    help="with --block-weight-all, scale each block's weight by how faint it is against "
                         "the table (ttlib.vdm.model.contrast_emphasis)")
    ap.add_argument("--faint-oversample", type=float, default=0.0,
                    help="draw each clip in proportion to its named block's contrast factor to this "
                         "power (ttlib.vdm.clips.ClipDataset.faint_pick_weights; 0: alike)")
    ap.add_argument("--twin-oversample", type=float, default=0.0,
                    help="draw the clips whose named block has a colour twin (same colour, other shape) "
                         "this many times as often (ttlib.vdm.clips.ClipDataset.twin_pick_weights, "
                         "0: alike)")
    ap.add_argument("--end-weight", type=float, default=0.0,
                    help="weight the diffusion loss on the clip's last frames: the last 1 + S times the "
                         "first (ttlib.vdm.model.end_weights)")
    ap.add_argument("--init", help="the checkpoint to start from (default: the shipped V+L)")
    ap.add_argument("--lr", type=float, default=MORE["lr"])
    ap.add_argument("--run-name", default="vdm_VL_more", help="the run folder under runs/vdm/")
    ap.add_argument("--data", default="train",
                    help="episode folders under runs/data, comma-separated ("
                         "train,train_second gives every first frame two prompts)")
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    ae = load_autoencoder(checkpoint_path("vdm_autoencoder"))
    episodes = [ep for name in args.data.split(",")
                for ep in load_folder(config.RUNS / "data" / name, ood=False)]
    res = train_video_stage("stage1", episodes, ae, mode="VL",
                            init=args.init or checkpoint_path("vdm_VL"), run_dir=config.RUNS / "vdm" / args.run_name,
                            settings={**MORE, "lr": args.lr, "steps": args.steps,
                                      "motion_weight": args.motion_weight,
                                      "locator_weight": args.locator_weight,
                                      "locator_clips": args.locator_clips,
                                      "locator_diffuse": args.locator_diffuse,
                                      "track_weight": args.track_weight,
                                      "block_weight": args.block_weight,
                                      "block_weight_all": args.block_weight_all,
                                      "block_contrast": args.block_contrast,
                                      "faint_oversample": args.faint_oversample,
                                      "twin_oversample": args.twin_oversample,
                                      "end_weight": args.end_weight},
                            unet={"locator": True} if args.locator_weight or args.track_weight else None,
                            progress=True)
    located = res.metrics.get("locator_loss", [])
    tracked = res.metrics.get("track_loss", [])
    print("done", res.wall_time_s, sum(res.losses[-100:]) / 100,
          "locator (last 100)", sum(located[-100:]) / max(1, len(located[-100:])),
          "track (last 100)", sum(tracked[-100:]) / max(1, len(tracked[-100:])))
