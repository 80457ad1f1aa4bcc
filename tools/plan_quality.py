"""PSNR, SSIM and alignment of V+L plans under a few sampler settings, on the first in-distribution
scenes: where do the plans lose against copying the first frame, and is one model better than
another? The question every locator leg was shipped on. Validation scenes by default, where models
are chosen (`--split test`: the benchmark's test scenes; `--split train`: the first scenes of
runs/data/train, the model's own: a fit or a generalisation gap?).

    python tools/plan_quality.py [--vl CHECKPOINT] [--episodes 8] [--guidance 1:3,1:1.5,1:1] [--steps 25]
                                  [--guidance-drop all,context] [--split val] [--ood] [--skip K] [--twin-only]

Printed per setting: PSNR and SSIM of the plans against the expert's clip (all frames, and the
generated frames 1..T-1 alone), the copy-the-first-frame baseline's, the autoencoder's own
reconstruction of the expert's clip (the ceiling a plan cannot pass), and the judge's aligned rate;
then the judge's broken rules, counted, the aligned plans by the named block's colour,
each scene's verdict with its numbers (the input of tools/compare_plans.py), and the plans split by
whether the named block has a colour twin (the same colour, the other shape).
"""
from __future__ import annotations

import argparse
import time

import numpy as np
import torch


def scene_seeds(split: str, episodes: int, skip: int = 0, twin_only: bool = False) -> list[int]:
    """The seeds of a split's scenes ``skip`` to ``skip + episodes``, in order; with ``twin_only``
    the first ``episodes`` after the ``skip`` whose named block has a colour twin."""
    from ttlib import config

    if split == "train":   # runs/data/train's scenes; seeds 0:24 are the samples, never trained on
        from ttlib.reproduce import TRAIN_SEEDS

        first = config.parse_seeds(TRAIN_SEEDS, within="train")
    else:
        first = range(*config.seed_range(split))
    if not twin_only:
        return list(first[skip:skip + episodes])
    from ttlib.sim.tasks import colour_twin, sample_episode_spec

    out = []
    for seed in first[skip:]:
        scene, task = sample_episode_spec(seed, ood=False)
        if colour_twin(scene, task.pick) is not None:
            out.append(int(seed))
            if len(out) == episodes:
                break
    return out


def by_colour(episodes, verdicts) -> dict[str, tuple[int, int]]:
    """{colour of the named block: (plans aligned, plans)} (grey blocks failed most: 0 of 11 once)."""
    from ttlib.sim.tasks import Task

    out: dict[str, list[int]] = {}
    for e, v in zip(episodes, verdicts):
        colour = e.scene["blocks"][Task.from_dict(e.task).pick]["colour"]
        out.setdefault(colour, [0, 0])
        out[colour][0] += int(v.aligned)
        out[colour][1] += 1
    return {c: (k, n) for c, (k, n) in out.items()}


def rule_of(failure: str) -> str:
    """A judge's failure sentence without its numbers and block indices, so that equal rules count
    together."""
    words = failure.split(" (")[0].split()
    return " ".join("N" if any(c.isdigit() for c in w) else w for w in words)


def main() -> None:
    from ttlib.bench.vdm import _chw, difference_line, minus_copy, record_scenes
    from collections import Counter

    from ttlib.eval.alignment import intent_of, judge, names_a_colour_twin, subsample
    from ttlib.eval.rates import rate_with_interval
    from ttlib.eval.video import compare_videos
    from ttlib.vdm.frames import to_uint8
    from ttlib.vdm.sampling import default_autoencoder, default_model, generate
    from ttlib.vdm.training import load_video_model

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--vl", help="a V+L checkpoint (default: the shipped one)")
    ap.add_argument("--episodes", type=int, default=8)
    ap.add_argument("--guidance", default="1:3,1:1.5,1:1")
    ap.add_argument("--steps", type=int, default=25)
    ap.add_argument("--guidance-drop", default="all,context",
                    help="what guidance's unconditional branch lacks, one or more (ttlib.vdm.generate)")
    ap.add_argument("--plain", action="store_true",
                    help="decode without the static-camera prior (generate's keep_still=False)")
    ap.add_argument("--churn", default="0",
                    help="EDM's S_churn, one or more (generate's churn): 0 is deterministic Heun")
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--split", default="val", choices=("val", "test", "train"),
                    help="which scenes: validation (default: choose models here), the test scenes the "
                         "benchmark reports, or the training scenes themselves (how far the model fits "
                         "what it saw)")
    ap.add_argument("--ood", action="store_true",
                    help="the split's seeds as OOD scenes (four identical blocks): an OOD "
                         "validation set apart from the benchmark's OOD test range")
    ap.add_argument("--twin-only", action="store_true",
                    help="only scenes whose named block has a colour twin (the same colour, the other "
                         "shape), the first --episodes of them after --skip")
    ap.add_argument("--skip", type=int, default=0,
                    help="leave out the split's first K seeds: the scenes earlier choices were made on, so "
                         "that a new choice is judged on fresh ones (notes/LOG.md says where the fresh "
                         "validation seeds start)")
    args = ap.parse_args()
    if args.skip < 0 or args.episodes < 1:
        ap.error("--skip must be at least 0 and --episodes at least 1")
    if args.ood and args.twin_only:
        ap.error("--twin-only needs in-distribution scenes: an OOD scene's four blocks look alike")
    torch.set_num_threads(args.threads)
    model = load_video_model(args.vl) if args.vl else default_model("vdm_VL")
    ae = default_autoencoder()
    T = model.settings["num_frames"]
    seeds = scene_seeds(args.split, args.episodes, args.skip, args.twin_only)
    eps, _ = record_scenes(seeds, args.ood, progress=False)
    real = np.stack([subsample(e.frames, T) for e in eps])
    rows = []
    reasons = {}
    scenes = {}     # each plan's verdict, to read which scenes fail and by how much
    scores = {}     # each V+L setting's compare_videos, for the paired comparison with copying

    def row(name, videos):
        """One table row; returns the judge's verdict on each video and compare_videos' result."""
        a = compare_videos(_chw(videos), _chw(real))
        later = compare_videos(_chw(videos[:, 1:]), _chw(real[:, 1:]))
        verdicts = [judge(v, intent_of(e)) for v, e in zip(videos, eps)]
        aligned = float(np.mean([v.aligned for v in verdicts]))
        rows.append((name, a["psnr_db"], a["ssim"], later["psnr_db"], later["ssim"], aligned))
        return verdicts, a

    _, copy = row("copy the first frame", np.repeat(real[:, :1], T, 1))
    with torch.no_grad():
        recon = np.stack([to_uint8(ae.decode(ae.encode(torch.from_numpy(v).permute(0, 3, 1, 2).contiguous())))
                          .permute(0, 2, 3, 1).numpy() for v in real])
    row("autoencoder of the expert's clip", recon)
    for drop in args.guidance_drop.split(","):
        for g, churn in [(g, c) for g in args.guidance.split(",") for c in args.churn.split(",")]:
            lo, hi = (float(x) for x in g.split(":"))
            churn = float(churn)
            t0 = time.perf_counter()
            plans = np.stack([generate(e.frames[0], e.prompt, steps=args.steps, seed=int(e.seed), model=model,
                                       autoencoder=ae, guidance=(lo, hi), guidance_drop=drop,
                                       keep_still=False if args.plain else None, churn=churn) for e in eps])
            name = (f"V+L plans, guidance {lo:g} -> {hi:g} without {drop}" + (", plain" if args.plain else "")
                    + (f", churn {churn:g}" if churn else ""))
            verdicts, scores[name] = row(f"{name} ({(time.perf_counter() - t0) / len(eps):.1f} s a plan)", plans)
            reasons[name] = Counter(rule_of(f) for v in verdicts for f in v.failures)
            scenes[name] = [(int(e.seed), e.prompt, v) for e, v in zip(eps, verdicts)]
    split = {"val": "validation", "test": "test", "train": "training"}[args.split]
    kind = "OOD" if args.ood else ("in-distribution colour-twin" if args.twin_only else "in-distribution")
    print(f"{args.vl or 'shipped V+L'}: {len(eps)} {kind} {split} scenes (seeds {seeds[0]}-{seeds[-1]}), "
          f"{args.steps} Heun steps")
    print("| video | PSNR (dB) | SSIM | PSNR frames 1.. | SSIM frames 1.. | aligned |")
    print("|---|---|---|---|---|---|")
    for name, p, s, pl, sl, al in rows:
        print(f"| {name} | {p:.2f} | {s:.3f} | {pl:.2f} | {sl:.3f} | {al:.2f} |")
    if len(eps) >= 2:   # each V+L setting minus copying, scene by scene
        for name, a in scores.items():
            for m, d in minus_copy(a, copy).items():
                print(difference_line(f"{name} minus copying", m, d))
    has_twin = [names_a_colour_twin(e) for e in eps]   # the same for every setting
    for name, verdicts in scenes.items():   # how sure each aligned rate is on this many scenes
        k = sum(v.aligned for _, _, v in verdicts)
        print(f"{name}: aligned {rate_with_interval(k, len(verdicts))}, 95 % Wilson interval")
    for name, tally in reasons.items():   # the judge's broken rules (a plan can break several)
        print(f"\n{name}: the judge's broken rules over {len(eps)} plans")
        for rule, n in tally.most_common():
            print(f"  {n:3d}  {rule}")
        print(f"\n{name}: aligned by the named block's colour")
        for colour, (k, n) in sorted(by_colour(eps, [v for _, _, v in scenes[name]]).items()):
            print(f"  {colour:8s} {k:3d} / {n}")
        print(f"\n{name}: each scene (SSIM minus copying's)")
        by = {True: [], False: []}   # where the SSIM lost against copying lies
        for (seed, prompt, v), sv, sc in zip(scenes[name], scores[name]["ssim_per_video"], copy["ssim_per_video"]):
            print(f"  seed {seed} {prompt!r} ({sv - sc:+.3f}): " + ("aligned" if v.aligned else "; ".join(v.failures)))
            by[bool(v.aligned)].append(sv - sc)
        for ok, ds in by.items():
            if ds:
                print(f"  {'aligned' if ok else 'not aligned'}: {len(ds)} plans, SSIM minus copying's "
                      f"mean {np.mean(ds):+.4f}, ahead on {sum(d > 0 for d in ds)}")
        print(f"\n{name}: by whether the named block has a colour twin")
        twins = {True: [], False: []}
        for t, (_, _, v), sv, sc in zip(has_twin, scenes[name], scores[name]["ssim_per_video"], copy["ssim_per_video"]):
            twins[t].append((bool(v.aligned), sv - sc))
        for twin, cases in twins.items():
            if cases:
                print(f"  {'colour twin' if twin else 'no twin':11s} aligned {sum(a for a, _ in cases):3d} / "
                      f"{len(cases)}, SSIM minus copying's mean {np.mean([d for _, d in cases]):+.4f}")


if __name__ == "__main__":
    main()
