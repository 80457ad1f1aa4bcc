"""Would the model's own locator pick the right plan among several (session 23)? A probe.

    python tools/rerank_probe.py [--vl CHECKPOINT] [--episodes 24] [--skip 128] [--candidates 4]

For each validation scene, K plans from K noise seeds. Each plan is judged (the simulator's intent:
the measurement, never seen by the planner) and scored by the planner alone: the locator head's
two maps, read on the conditional branch at the first evaluation (where does the named block start,
where must it end), against where the plan's latents change between the first and the last frame.
A plan that moves the named block to its goal puts its change where the two maps point.

    change(cell) = || z_last(cell) - z_first(cell) ||,   score = sum_cells (P + G)(cell) change(cell) / sum change

It prints, per scene, each plan's verdict and score, and then: how many plans align, how often the
best-scored plan aligns, and how often any plan does (the most a perfect chooser could give). The
score is also taken on the denoiser's estimate at a few early steps (``--early``), where a chooser
could stop the losers before they cost a whole plan.
"""
from __future__ import annotations

import argparse
import time

import numpy as np
import torch


def change_score(latents: torch.Tensor, maps: torch.Tensor) -> float:
    """latents (T, C, h, w) of one plan; maps (2, h*w) probabilities (pick, goal) -> the share of the
    plan's first-to-last change that lies under the two maps."""
    change = (latents[-1] - latents[0]).float().norm(dim=0).flatten()       # (h*w,)
    return float((maps.sum(0) * change).sum() / change.sum().clamp(min=1e-8))


def main() -> None:
    from ttlib.bench.vdm import record_scenes
    from ttlib.eval.alignment import intent_of, judge
    from ttlib.vdm.sampling import default_autoencoder, default_model, generate
    from ttlib.vdm.training import load_video_model
    from plan_quality import scene_seeds

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--vl")
    ap.add_argument("--episodes", type=int, default=24)
    ap.add_argument("--skip", type=int, default=128)
    ap.add_argument("--candidates", type=int, default=4)
    ap.add_argument("--early", default="4,6,8,10", help="Heun steps at which the estimate is scored too")
    ap.add_argument("--threads", type=int, default=2)
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    model = load_video_model(args.vl) if args.vl else default_model("vdm_VL")
    ae = default_autoencoder()
    early = [int(s) for s in args.early.split(",")] if args.early else []
    seeds = scene_seeds("val", args.episodes, args.skip)
    eps, _ = record_scenes(seeds, False, progress=False)

    record = {}
    plain = model.denoise

    def watched(x, sigma, *rest):        # keep the conditional branch's estimate and maps
        d = plain(x, sigma, *rest)
        record.setdefault("d", []).append(d[0].detach().clone())
        if "maps" not in record:
            record["maps"] = torch.softmax(model.denoiser.net.unet.last_locator[0].float(), -1)
        return d

    model.denoise = watched
    rows = []
    t0 = time.perf_counter()
    for e in eps:
        intent = intent_of(e)
        cands = []
        for k in range(args.candidates):
            record.clear()
            video, lat = generate(e.frames[0], e.prompt, seed=int(e.seed) + 7919 * k, model=model,
                                  autoencoder=ae, guidance=(1.0, 3.0), guidance_drop="all",
                                  return_latents=True)
            maps = record["maps"]
            scores = {"final": change_score(lat[0], maps)}
            for m in early:          # call 2m is the first evaluation of Heun step m
                scores[m] = change_score(record["d"][2 * m], maps)
            cands.append((judge(video, intent).aligned, scores))
        rows.append((e, cands))
        print(f"seed {e.seed} {e.prompt!r}: " + "  ".join(
            f"{'A' if a else '-'} {s['final']:.3f}" for a, s in cands), flush=True)
    print(f"{len(eps)} scenes x {args.candidates} plans, {time.perf_counter() - t0:.0f} s")
    n = len(rows)
    first = sum(c[0][0] for _, c in rows)
    anyone = sum(any(a for a, _ in c) for _, c in rows)
    every = sum(a for _, c in rows for a, _ in c)
    print(f"plans aligned: {every} / {n * args.candidates}; the first seed's: {first} / {n}; "
          f"any of {args.candidates}: {anyone} / {n}")
    for key in ["final", *early]:
        for k in range(2, args.candidates + 1):
            chosen = sum(max(c[:k], key=lambda t: t[1][key])[0] for _, c in rows)
            print(f"  best of the first {k} by the score at {key if key == 'final' else f'step {key}'}: "
                  f"{chosen} / {n}")


if __name__ == "__main__":
    main()
