"""The video model's EDM loss on training clips and on held-out clips, for one or more V+L
checkpoints: lower training loss with higher held-out loss is overfitting (session 5).

    python tools/vdm_heldout_loss.py CKPT [CKPT ...] [--train runs/data/train] [--batches 40]

Held out: data_samples/episodes (seeds 0:24, outside the training range 100:2000). Every checkpoint
sees the same clips, noise levels and noise (fixed seeds), without conditioning dropout.
"""
import argparse

import torch


def mean_loss(model, data, batches: int, seed: int = 0) -> float:
    from ttlib.vdm.model import video_loss

    g = torch.Generator().manual_seed(seed)
    total = 0.0
    with torch.no_grad():
        for i in range(batches):
            batch = data.sample(4, g)
            torch.manual_seed(seed * 1000 + i)       # the same sigmas and noise for every model
            total += float(video_loss(model, batch, cond_dropout=0.0)[0])
    return total / batches


def main() -> None:
    from ttlib import config
    from ttlib.data.episodes import load_folder
    from ttlib.vdm.clips import ClipDataset
    from ttlib.vdm.sampling import checkpoint_path
    from ttlib.vdm.training import load_autoencoder, load_video_model

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("checkpoints", nargs="+")
    ap.add_argument("--train", default=str(config.RUNS / "data" / "train"))
    ap.add_argument("--batches", type=int, default=40)
    args = ap.parse_args()
    torch.set_num_threads(1)
    ae = load_autoencoder(checkpoint_path("vdm_autoencoder"))
    v = config.profile_dict()["vdm"]
    sets = {"train": load_folder(args.train, limit=24, ood=False),
            "held out": load_folder(config.DATA_SAMPLES / "episodes", ood=False)}
    data = {k: ClipDataset(eps, ae, num_frames=v["frames"], flip_p=0.0,
                           noise_aug_strength=v["noise_aug_strength"], progress=False)
            for k, eps in sets.items()}
    for ckpt in args.checkpoints:
        model = load_video_model(ckpt)
        print(ckpt, "  ".join(f"{k} {mean_loss(model, d, args.batches):.4f}" for k, d in data.items()))


if __name__ == "__main__":
    main()
