"""Where do the plans lose SSIM against copying the first frame, and does the detail the
autoencoder lost on the live frame win it back? (Measured: the detail alone won 0.002 of SSIM; pulling the near-still latent cells
onto the first frame's won 0.014-0.025: the probe behind ttlib.vdm.still.)

    python tools/detail_probe.py [--vl CHECKPOINT] [--split val] [--skip 344] [--episodes 24]
                                 [--taus 0.05,0.1,0.2] [--kappas 0.3,0.6] [--guidance 1:3]
                                 [--guidance-drop all]

A plan's frames are decoded from latents, so even a perfect plan is only as sharp as the
autoencoder, while copying the first frame keeps every pixel of it. The live frame x_0 is known
exactly, so the autoencoder's error on it, r = x_0 - D(E(x_0)), can be added back:

    plain        x_t = D(z_t)
    detail       x_t = D(z_t) + r                        (everywhere)
    gated tau    x_t = D(z_t) + m_t * r,   m_t = exp(-(|D(z_t) - D(E(x_0))| / tau)^2)
    snap kappa   z_t <- z_t + g_t * (E(x_0) - z_t),   g_t = exp(-(|z_t - E(x_0)| / kappa)^2),
                 then gated detail: latent cells that nearly show the first frame are put onto it
    hard kappa   the same with g_t = sigmoid((kappa - |z_t - E(x_0)|) / (kappa / 10)), nearly a step
                 (what generate's keep_still does, ttlib.vdm.still)
    still cells  one soft gate per cell for the whole clip, from max_t |z_t - E(x_0)|

The same plans' latents (one V+L plan per scene, regular prompt) are decoded each way. Printed per
decoding: PSNR and SSIM against the expert's clip, SSIM on the windows where the clip changed
nothing and where it changed something (`ttlib.eval.video.ssim_by_region`), and the judge's
aligned count; copying the first frame and the autoencoder's reconstruction of the truth for
reference.
"""
from __future__ import annotations

import argparse
import time

import numpy as np
import torch


def add_first_frame_detail(frames: torch.Tensor, first_frame, autoencoder, tau: float | None = 0.1):
    """``ttlib.vdm.still.add_first_frame_detail`` for a live frame given as the camera gives it,
    (H, W, 3) uint8."""
    from ttlib.vdm.sampling import check_first_frame
    from ttlib.vdm.still import add_first_frame_detail as add

    return add(frames, check_first_frame(first_frame, autoencoder.cfg.image_hw), autoencoder, tau=tau)


def keep_still_cells(z: torch.Tensor, z0: torch.Tensor, kappa: float, grow: int = 0) -> torch.Tensor:
    """Latents (T, C, h, w) with the cells the plan never moves far from the first frame's latent
    z0 (1, C, h, w) put onto z0: g = exp(-(max_t |z_t - z0| / kappa)^2), one gate per cell for the
    whole clip; ``grow`` cells of max-pooling first widen what counts as visited."""
    change = (z - z0).abs().mean(1, keepdim=True).amax(0, keepdim=True)      # (1, 1, h, w)
    if grow:
        change = torch.nn.functional.max_pool2d(change, 2 * grow + 1, stride=1, padding=grow)
    g = torch.exp(-(change / kappa) ** 2)
    return z + g * (z0 - z)


def main() -> None:
    from plan_quality import scene_seeds

    from ttlib.bench.vdm import _chw, record_scenes
    from ttlib.eval.alignment import intent_of, judge, subsample
    from ttlib.eval.video import compare_videos, ssim_by_region
    from ttlib.vdm.frames import to_uint8
    from ttlib.vdm.sampling import default_autoencoder, default_model, generate
    from ttlib.vdm.still import snap_still_cells
    from ttlib.vdm.training import load_video_model

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--vl", help="V+L checkpoint (default: the shipped one)")
    ap.add_argument("--split", default="val", choices=("val", "test", "train"))
    ap.add_argument("--skip", type=int, default=344)
    ap.add_argument("--episodes", type=int, default=24)
    ap.add_argument("--taus", default="0.05,0.1,0.2")
    ap.add_argument("--kappas", default="0.3,0.6")
    ap.add_argument("--only", default="", help="decode only these (comma-separated names) besides "
                    "copying and the plain plans, e.g. 'hard snap 0.5 + detail 0.1'")
    ap.add_argument("--hard-kappas", default="", help="near-hard per-frame gates, e.g. 0.3,0.4")
    ap.add_argument("--still-kappas", default="", help="gates from each cell's largest change, e.g. 0.3,0.6,1")
    ap.add_argument("--guidance", default="1:3", help="first:last frame's guidance scale")
    ap.add_argument("--guidance-drop", default="all", choices=("all", "context"))
    ap.add_argument("--steps", type=int, default=25)
    args = ap.parse_args()
    taus = [float(t) for t in args.taus.split(",") if t]
    guidance = tuple(float(g) for g in args.guidance.split(":"))
    kappas = [float(k) for k in args.kappas.split(",") if k]

    model = load_video_model(args.vl) if args.vl else default_model()
    ae = default_autoencoder()
    T = model.settings["num_frames"]
    eps, _ = record_scenes(scene_seeds(args.split, args.episodes, args.skip), False, progress=False)
    real = np.stack([subsample(e.frames, T) for e in eps])
    t0 = time.perf_counter()
    latents = [generate(e.frames[0], e.prompt, steps=args.steps, seed=int(e.seed), model=model,
                        autoencoder=ae, return_latents=True, guidance=guidance,
                        guidance_drop=args.guidance_drop)[1][0] for e in eps]
    print(f"# {len(eps)} scenes ({args.split}, from {args.skip}), guidance {args.guidance} without "
          f"{args.guidance_drop}, {time.perf_counter() - t0:.0f} s of plans")

    decodings = {"copy first frame": lambda i, z: np.repeat(real[i][:1], T, 0)}

    def as_plan(x, i):
        """Frames in [-1, 1] -> (T, H, W, 3) uint8 with frame 0 the live frame, as `generate` does."""
        out = to_uint8(x).permute(0, 2, 3, 1).numpy()
        out[0] = eps[i].frames[0]
        return out

    def decode_with(tau):
        def f(i, z):
            with torch.no_grad():
                return as_plan(add_first_frame_detail(ae.decode(z), eps[i].frames[0], ae, tau=tau), i)
        return f

    def plain(i, z):
        with torch.no_grad():
            return as_plan(ae.decode(z), i)

    def reconstruction(i, z):
        with torch.no_grad():
            clip = torch.from_numpy(real[i]).permute(0, 3, 1, 2)
            return to_uint8(ae.decode(ae.encode(clip))).permute(0, 2, 3, 1).numpy()

    decodings["autoencoder on the truth"] = reconstruction
    decodings["plain"] = plain
    decodings["detail, no gate"] = decode_with(None)
    for t in taus:
        decodings[f"detail, gate tau {t:g}"] = decode_with(t)

    def latent_gated(move, tau):
        # latents moved by ``move(z, z0)`` (z0 the first frame's latent), decoded, then the pixel
        # detail added (tau; None: none)
        def f(i, z):
            with torch.no_grad():
                z0 = ae.encode(torch.from_numpy(eps[i].frames[0]).permute(2, 0, 1)[None])
                x = ae.decode(move(z, z0))
                if tau is not None:
                    x = add_first_frame_detail(x, eps[i].frames[0], ae, tau=tau)
                return as_plan(x, i)
        return f

    def soft_pull(kappa):
        # cells whose latent lies within about kappa of the first frame's are pulled onto it
        return lambda z, z0: z + torch.exp(-((z - z0).abs().mean(1, keepdim=True) / kappa) ** 2) * (z0 - z)

    for k in kappas:
        decodings[f"latent snap {k:g} + detail {taus[-1]:g}"] = latent_gated(soft_pull(k), taus[-1])

    # "hard", the near-hard gate per frame that generate's keep_still uses; "still
    # cells", one gate per cell for the whole clip from the most the plan ever moves that cell
    hard = lambda kappa: lambda z, z0: snap_still_cells(z, z0, kappa)                      # noqa: E731
    whole_clip = lambda kappa, grow: lambda z, z0: keep_still_cells(z, z0, kappa, grow)    # noqa: E731
    for k in [float(v) for v in args.hard_kappas.split(",") if v]:
        decodings[f"hard snap {k:g}"] = latent_gated(hard(k), None)
        for t in taus:
            decodings[f"hard snap {k:g} + detail {t:g}"] = latent_gated(hard(k), t)

    for k in [float(v) for v in args.still_kappas.split(",") if v]:
        for grow in (0, 1):
            decodings[f"still cells {k:g} grow {grow}"] = latent_gated(whole_clip(k, grow), None)
            decodings[f"still cells {k:g} grow {grow} + detail {taus[-1]:g}"] = latent_gated(
                whole_clip(k, grow), taus[-1])

    if args.only:
        keep = {"copy first frame", "plain", *(n.strip() for n in args.only.split(","))}
        decodings = {k: f for k, f in decodings.items() if k in keep}

    # where SSIM is lost: windows that see a pixel the expert's clip changed (moving) or none (still)
    print(f"# windows of frames 1..T-1 that see a change: "
          f"{ssim_by_region(_chw(real), _chw(real))['moving_fraction']:.2f}")
    for name, f in decodings.items():
        videos = np.stack([f(i, z) for i, z in enumerate(latents)])
        cmp = compare_videos(_chw(videos), _chw(real))
        gen = compare_videos(_chw(videos[:, 1:]), _chw(real[:, 1:]))
        split = ssim_by_region(_chw(videos), _chw(real))
        still, move = split['still'], split['moving']
        aligned = sum(judge(v, intent_of(e)).aligned for v, e in zip(videos, eps))
        print(f"{name:28s} PSNR {cmp['psnr_db']:.2f}  SSIM {cmp['ssim']:.3f}  "
              f"(frames 1..T-1: {gen['psnr_db']:.2f} / {gen['ssim']:.3f}; still {still:.3f}, "
              f"moving {move:.3f})  aligned {aligned} / {len(eps)}")


if __name__ == "__main__":
    main()
