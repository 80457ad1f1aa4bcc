"""How well a V+L model's locator head points at the named block and at its goal.
(A head trained at SVD's own noise levels named the block at chance at sigma 80: why the locator's
clips are drawn at sigma 20-80.)

    python tools/locator_probe.py CKPT [--data val_vdm] [--sigmas 80,10,1] [--seed 0]

For each held-out demonstration (runs/data/<data>, in-distribution scenes only) one clip, noised at
each sigma, one denoiser pass with its prompt: the pick map's most likely cell against the named
block's start, the goal map's against the goal, and whether the block nearest the pick cell is the
named one (chance: one over the blocks on the table); the track: the pick map on
frames 1..T-1 against where the named block is in each, the fraction within 1.5 cells. At sigma
80 the frames carry nothing, so only the prompt and the first frame can answer. Record the folder once with
`python -m ttlib data record --episodes 32 --seeds 1000030:1000062 --out runs/data/val_vdm`.
"""
import argparse

import numpy as np
import torch

from ttlib import config
from ttlib.data.episodes import load_folder
from ttlib.eval.alignment import intent_of
from ttlib.vdm.clips import ClipDataset
from ttlib.vdm.locator import pixel_to_cell, pixels_to_cells, predicted_cells
from ttlib.vdm.sampling import checkpoint_path
from ttlib.vdm.training import load_autoencoder, load_video_model


@torch.no_grad()
def probe(model, ae, episodes, sigmas, seed=0):
    v = config.profile_dict()["vdm"]
    data = ClipDataset(episodes, ae, num_frames=v["frames"], flip_p=0.0, jitter=False,
                       noise_aug_strength=v["noise_aug_strength"], progress=False, points=True)
    unet = model.denoiser.net.unet
    gen = torch.Generator().manual_seed(seed)
    intents = [intent_of(ep) for ep in episodes]
    rows = {}
    for sigma in sigmas:
        hits = {"pick": [], "goal": [], "named": [], "pick_err": [], "goal_err": [], "track": []}
        for e, intent in enumerate(intents):
            clip = data.clip(e, jitter=False)
            x0 = clip["latents"][None]
            first = clip["frames"][:1]
            first_latent = ae.encode(first, noise_aug_strength=v["noise_aug_strength"], generator=gen)
            x = x0 + sigma * torch.randn(x0.shape, generator=gen)
            context, mask = model.context(first, [clip["prompt"]])
            model.denoise(x, torch.tensor([float(sigma)]), first_latent, context, mask)
            cells = predicted_cells(unet.last_locator, x0.shape[-2:])[0].float()       # (2, 2)
            hw, lhw = first.shape[-2:], x0.shape[-2:]
            true = torch.tensor([pixel_to_cell(intent.pick_px, hw, lhw), pixel_to_cell(intent.goal_px, hw, lhw)])
            err = (cells - true).norm(dim=-1)
            hits["pick_err"].append(float(err[0]))
            hits["goal_err"].append(float(err[1]))
            hits["pick"].append(float(err[0] <= 1.5))
            hits["goal"].append(float(err[1] <= 1.5))
            starts = [pixel_to_cell(intent.start_px(i), hw, lhw) for i in range(len(intent.colours))]
            d = [float((cells[0] - torch.tensor(s)).norm()) for s in starts]
            hits["named"].append(float(int(np.argmin(d)) == intent.pick))
            at = predicted_cells(unet.last_track[:, 1:], lhw)[0].float()              # frames 1..
            rows_, cols_ = pixels_to_cells(data.tracks[e][clip["index"]][1:], hw, lhw)
            off = (at - torch.stack([rows_, cols_], -1)).norm(dim=-1)
            hits["track"].append(float((off <= 1.5).float().mean()))
        rows[sigma] = {k: float(np.mean(x)) for k, x in hits.items()}
    chance = float(np.mean([1.0 / len(intent.colours) for intent in intents]))
    return rows, chance


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("checkpoint")
    ap.add_argument("--data", default="val_vdm")
    ap.add_argument("--sigmas", default="80,10,1")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--threads", type=int, default=2)
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    model = load_video_model(args.checkpoint)
    if model.denoiser.net.unet.locator is None:
        raise SystemExit(f"{args.checkpoint} has no locator head (UNetConfig.locator)")
    ae = load_autoencoder(checkpoint_path("vdm_autoencoder"))
    episodes = load_folder(config.RUNS / "data" / args.data, ood=False)
    rows, chance = probe(model, ae, episodes, [float(s) for s in args.sigmas.split(",")], args.seed)
    print(f"{args.checkpoint}: {len(episodes)} held-out demonstrations (runs/data/{args.data})")
    print("| sigma | pick within 1.5 cells | nearest block is the named one | goal within 1.5 cells "
          "| mean error pick / goal (cells) | track within 1.5 cells (frames 1..) |")
    print("|---|---|---|---|---|---|")
    for sigma, r in rows.items():
        print(f"| {sigma:g} | {r['pick']:.2f} | {r['named']:.2f} (chance {chance:.2f}) | {r['goal']:.2f} "
              f"| {r['pick_err']:.2f} / {r['goal_err']:.2f} | {r['track']:.2f} |")
