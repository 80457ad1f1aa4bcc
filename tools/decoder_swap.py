"""Which decoder makes the best video plans? Decode the same plans' latents with several decoders.

    python tools/decoder_swap.py AE_CKPT [AE_CKPT ...] [--episodes 16] [--cache runs/vdm/plan_latents.pt]

The autoencoders must share one encoder (a decoder fine-tune freezes it): then the first-frame
latent, and so every plan's latents, are the same for all of them, and decoding cached latents with
decoder D gives exactly the frames `bench vdm` would score with D shipped. Plans come from the shipped
stage 0, V and V+L (regular prompt) models on the first N in-distribution test scenes, made once and
cached. Printed per decoder: reconstruction PSNR on those scenes' frames (every 4th), then PSNR / SSIM
/ TTFD of each variant's decoded plans against the expert's clips.
"""
from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
import torch


def main() -> None:
    from ttlib import config
    from ttlib.bench.vdm import CHECKPOINTS, VARIANTS, _chw, record_scenes
    from ttlib.eval.alignment import subsample
    from ttlib.eval.video import compare_videos, ttfd
    from ttlib.vdm.autoencoder import encoder_fingerprint, reconstruction_psnr
    from ttlib.vdm.features import load_feature_net
    from ttlib.vdm.frames import to_uint8
    from ttlib.vdm.sampling import checkpoint_path, default_model, generate
    from ttlib.vdm.training import episode_frames, load_autoencoder

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("autoencoders", nargs="+")
    ap.add_argument("--episodes", type=int, default=16)
    ap.add_argument("--cache", default=str(config.RUNS / "vdm" / "plan_latents.pt"))
    args = ap.parse_args()
    aes = [load_autoencoder(p) for p in args.autoencoders]
    for p, ae in zip(args.autoencoders[1:], aes[1:]):
        if encoder_fingerprint(ae) != encoder_fingerprint(aes[0]):
            raise SystemExit(f"{p} has another encoder than {args.autoencoders[0]}: its plans would differ")
    seeds = list(range(*config.seed_range("test")))[:args.episodes]
    eps, failed = record_scenes(seeds, False, progress=False)
    T = config.profile_dict()["vdm"]["frames"]
    real = _chw(np.stack([subsample(e.frames, T) for e in eps]))
    cache = Path(args.cache)
    cached = torch.load(cache) if cache.exists() else None
    if cached is not None and cached["seeds"] == seeds:
        latents = cached["latents"]
    else:
        latents = {}
        for k in VARIANTS:
            model = default_model(CHECKPOINTS[k])
            latents[k] = torch.cat([generate(e.frames[0], e.prompt if model.mode == "VL" else None,
                                             seed=int(e.seed), model=model, autoencoder=aes[0],
                                             return_latents=True)[1] for e in eps])
            print(f"plans {k}: {len(eps)}", flush=True)
        cache.parent.mkdir(parents=True, exist_ok=True)
        torch.save({"seeds": seeds, "latents": latents}, cache)
    features = load_feature_net(checkpoint_path("vdm_features"))
    for p, ae in zip(args.autoencoders, aes):
        rows = [f"{p}: reconstruction {reconstruction_psnr(ae, episode_frames(eps, 4)):.2f} dB"]
        for k, z in latents.items():
            with torch.no_grad():
                frames = to_uint8(ae.decode(z))                       # (N, T, 3, H, W)
            frames[:, 0] = real[:, 0]                                  # generate() keeps frame 0 as given
            cmp = compare_videos(frames, real)
            rows.append(f"  {k}: PSNR {cmp['psnr_db']:.2f}  SSIM {cmp['ssim']:.3f}  TTFD {ttfd(features, frames, real):.2f}")
        print("\n".join(rows), flush=True)


if __name__ == "__main__":
    main()
