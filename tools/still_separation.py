"""Can a plan's latents tell the table from a move? (Measured: the plan's change
on still cells has a median of 0.13-0.15, 90 % of it on moved cells lies above 0.7: a threshold,
ttlib.vdm.still's kappa, separates them.)

    python tools/still_separation.py [--split val] [--skip 344] [--episodes 24]

For each scene: one V+L plan (the shipped model, regular prompt, the plain latents before keep_still)
and the expert's clip encoded by the autoencoder. Per latent cell and frame, the change from the
first frame's latent c_t = |z_t - z_0| (the mean over channels), for the plan and for the truth.
Printed: the quantiles of the plan's change, grouped by how much the truth changed that cell. If the
plan's change on cells the truth left still sits well below its change on cells the truth moved,
a threshold on it (``ttlib.vdm.still``'s kappa) separates drift from motion.
"""
from __future__ import annotations

import argparse

import torch


def main() -> None:
    from plan_quality import scene_seeds

    from ttlib.bench.vdm import record_scenes
    from ttlib.eval.alignment import subsample
    from ttlib.vdm.sampling import default_autoencoder, default_model, generate

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--split", default="val", choices=("val", "test", "train"))
    ap.add_argument("--skip", type=int, default=344)
    ap.add_argument("--episodes", type=int, default=24)
    args = ap.parse_args()
    model, ae = default_model(), default_autoencoder()
    T = model.settings["num_frames"]
    eps, _ = record_scenes(scene_seeds(args.split, args.episodes, args.skip), False, progress=False)
    plan_max, true_max, plan_frame, true_frame = [], [], [], []
    with torch.no_grad():
        for e in eps:
            z = generate(e.frames[0], e.prompt, seed=int(e.seed), model=model, autoencoder=ae,
                         return_latents=True, guidance_drop="all")[1][0]
            zt = ae.encode(torch.from_numpy(subsample(e.frames, T)).permute(0, 3, 1, 2))
            cp, ct = (z - zt[:1]).abs().mean(1), (zt - zt[:1]).abs().mean(1)      # (T, h, w)
            plan_frame.append(cp[1:].flatten()), true_frame.append(ct[1:].flatten())
            plan_max.append(cp.amax(0).flatten()), true_max.append(ct.amax(0).flatten())
    q = torch.tensor([.1, .25, .5, .75, .9, .95])
    print(f"# {len(eps)} scenes ({args.split}, from {args.skip}); quantiles {q.tolist()}")
    for name, (a, b) in {"max over t": (plan_max, true_max), "per frame": (plan_frame, true_frame)}.items():
        a, b = torch.cat(a), torch.cat(b)
        print(name, "truth change quantiles", [round(x, 2) for x in b.quantile(q).tolist()])
        for lo, hi in [(0, 0.05), (0.05, 0.3), (0.3, 1), (1, 100)]:
            m = (b >= lo) & (b < hi)
            print(f"  truth in [{lo},{hi}) share {m.float().mean():.2f}: plan change quantiles",
                  [round(x, 2) for x in a[m].quantile(q).tolist()])


if __name__ == "__main__":
    main()
