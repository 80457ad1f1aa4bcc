"""Does a V+L model read its prompt? Its denoising loss with the right prompt and with the other
prompt of the same first frame, on both clips of each pair.

    python tools/prompt_loss_gap.py [CKPT ...] [--pairs 64] [--sigmas 0.5,2,8]

runs/data/train_second (record kind ``second_task``) holds, for each training seed, a second
demonstration on the same scene that picks another block. For a pair (clip of task A, clip of
task B, the same first frame) the loss of clip A is computed with prompt A and with prompt B, at
the same noise level and the same noise; a model that ignores its prompt scores both alike. Printed
per clip kind and noise level: the mean loss with the right prompt, with the swapped one, and their
ratio (above 1: the right prompt helps). A model trained on the demos alone has seen clip A with
prompt A; clip B is new to it, so B is the fair test of whether it reads the prompt.
Forward passes only, no flips, EMA weights.
"""
from __future__ import annotations

import argparse

import torch


def main() -> None:
    from ttlib import config
    from ttlib.data.episodes import load_folder
    from ttlib.diffusion.precond import edm_loss
    from ttlib.vdm.clips import ClipDataset
    from ttlib.vdm.sampling import checkpoint_path
    from ttlib.vdm.training import load_autoencoder, load_video_model

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("checkpoints", nargs="*", help="V+L checkpoints (default: the shipped one)")
    ap.add_argument("--pairs", type=int, default=64)
    ap.add_argument("--sigmas", default="0.5,2,8")
    ap.add_argument("--batch", type=int, default=8)
    args = ap.parse_args()
    torch.set_num_threads(2)
    ae = load_autoencoder(checkpoint_path("vdm_autoencoder"))
    first = {e.seed: e for e in load_folder(config.RUNS / "data" / "train", ood=False)}
    second = [e for e in load_folder(config.RUNS / "data" / "train_second", ood=False) if e.seed in first]
    second = second[:args.pairs]
    cache = config.RUNS / "vdm" / "latent_cache"
    sets = {"demo clip (task A)": ClipDataset([first[e.seed] for e in second], ae, flip_p=0.0, jitter=False,
                                         progress=False, cache_dir=cache),
            "second-task clip (task B)": ClipDataset(second, ae, flip_p=0.0, jitter=False, progress=False,
                                                cache_dir=cache)}
    other = {"demo clip (task A)": [e.prompt for e in second],
             "second-task clip (task B)": [first[e.seed].prompt for e in second]}
    sigmas = [float(s) for s in args.sigmas.split(",")]
    for path in args.checkpoints or [str(checkpoint_path("vdm_VL"))]:
        model = load_video_model(path)
        rows = []
        for (name, a), sigma in ((x, s) for x in sets.items() for s in sigmas):
            b_prompts = other[name]
            right = wrong = 0.0
            for i in range(0, len(second), args.batch):
                idx = list(range(i, min(i + args.batch, len(second))))
                clips = [a.clip(j) for j in idx]
                x0 = model.to_target(torch.stack([c["latents"] for c in clips]))
                first_frames = torch.stack([c["frames"][0] for c in clips])
                g = torch.Generator().manual_seed(i)
                first_latent = ae.encode(first_frames, noise_aug_strength=a.noise_aug_strength, generator=g)
                noise = torch.randn(x0.shape, generator=g)
                s = torch.full((len(idx),), sigma)
                for prompts, acc in (([c["prompt"] for c in clips], "right"), ([b_prompts[j] for j in idx], "wrong")):
                    with torch.no_grad(), torch.autocast("cpu", dtype=torch.bfloat16):
                        ctx, mask = model.context(first_frames, prompts)
                        loss = float(edm_loss(lambda x, sg: model.denoise(x, sg, first_latent, ctx, mask),
                                              x0, s, weight=model.denoiser.loss_weight, noise=noise))
                    if acc == "right":
                        right += loss * len(idx)
                    else:
                        wrong += loss * len(idx)
            n = len(second)
            rows.append(f"{name}, sigma {sigma:5.2f}: right prompt {right / n:.4f}, other block's prompt "
                        f"{wrong / n:.4f}, ratio {wrong / right:.3f}")
        print(path)
        for r in rows:
            print("  " + r)


if __name__ == "__main__":
    main()
