"""Benchmark of the gesture branch's ablations (the paper's Table 5) and of the branch trained on
automatic labels, every variant at one reduced budget (``ttlib.vdm.ablations``).

``python -m ttlib bench ablations [--variants full,naive,...] [--episodes N] [--seeds A:B]
[--ood-seeds C:D] [--json FILE]``

Each variant's checkpoint is its run's (``runs/ablations/NAME/checkpoint.pt``, the last step:
the rule fixed before any was measured); train one with ``python -m ttlib reproduce --stages
train_gesture_ablations``. Every plan gets the deictic prompt ("put this to there") and the scene's
recorded gesture; the judge says whether it moved the gestured block to its goal. JSON::

    {"variants": {NAME: {"in_distribution": {"deictic": f}, "ood": {"deictic": f},
                         "psnr": dB, "ssim": s, "fd": d, "training": {...}}},
     "episodes": n, "ood_episodes": n, "in_distribution_seeds": [...], "ood_seeds": [...], ...}

psnr / ssim / fd: the in-distribution plans against the expert's video (``bench vdm``'s metrics).
With ``--json`` naming an existing result of the same seeds, the variants measured before and not
named now are kept, so the table fills as variants finish training.
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

from ttlib.bench import earlier_result, same_scenes, write_json


def checkpoint_of(name: str) -> Path:
    """A variant's run checkpoint, or FileNotFoundError naming the reproduce stage."""
    from ttlib.vdm.ablations import run_dir

    path = run_dir(name) / "checkpoint.pt"
    if not path.exists():
        raise FileNotFoundError(f"no checkpoint for the {name!r} variant at {path}: train it with "
                                f"`python -m ttlib reproduce --stages train_gesture_ablations` "
                                f"(or ttlib.vdm.ablations.train_variant({name!r}))")
    return path


def training_record(path: Path) -> dict:
    """Steps, wall time and the settings of a run, from the checkpoint's JSON beside it."""
    meta = path.with_suffix(".json")
    if not meta.exists():
        return {}
    data = json.loads(meta.read_text())
    cfg = data.get("config", {})
    return {"steps": data.get("step"), "wall_time_s": data.get("wall_time_s"), "clips": cfg.get("clips"),
            "gesture_branch": cfg.get("gesture_model", {}).get("gesture_branch")}


def run(variants, episodes: int, seeds=None, ood_seeds=None, steps: int | None = None,
        progress: bool = True) -> dict:
    from tqdm.auto import tqdm

    from ttlib import config
    from ttlib.bench.align import load_row
    from ttlib.bench.rollouts import choose_seeds
    from ttlib.bench.vdm import _chw, plan_for, record_scenes, recorded_gesture
    from ttlib.eval.alignment import intent_of, judge, subsample
    from ttlib.eval.video import compare_videos, ttfd
    from ttlib.vdm.ablations import VARIANTS
    from ttlib.vdm.features import load_feature_net
    from ttlib.vdm.sampling import checkpoint_path, default_autoencoder

    unknown = [v for v in variants if v not in VARIANTS]
    if unknown:
        raise ValueError(f"unknown variants {unknown}: choose from {', '.join(VARIANTS)}")
    paths = {v: checkpoint_of(v) for v in variants}   # fail early, before any scene is recorded
    v = config.profile_dict()["vdm"]
    steps = steps or v["sampler"]["steps"]
    ae = default_autoencoder()
    features = load_feature_net(checkpoint_path("vdm_features"))
    all_seeds, flags = choose_seeds(episodes, seeds, ood_seeds)
    ind, failed_ind = record_scenes([s for s, f in zip(all_seeds, flags) if not f], False, progress)
    ood, failed_ood = record_scenes([s for s, f in zip(all_seeds, flags) if f], True, progress)
    real = _chw(np.stack([subsample(e.frames, v["frames"]) for e in ind]))
    table, verdicts = {}, {}
    bar = tqdm(total=len(variants) * (len(ind) + len(ood)), desc="plans", disable=not progress, leave=False)
    t0 = time.perf_counter()
    for name in variants:
        model = load_row("VLG", paths[name])
        cell, verdicts[name] = {}, {}
        for split, eps in (("in_distribution", ind), ("ood", ood)):
            videos, ok = [], []
            for ep in eps:
                video = plan_for(model, ae, ep, ep.deictic_prompt, recorded_gesture(ep), steps)
                ok.append(bool(judge(video, intent_of(ep)).aligned))
                videos.append(video)
                bar.update()
            cell[split] = {"deictic": float(np.mean(ok)) if ok else None}
            verdicts[name][split] = ok
            if split == "in_distribution":
                fake = _chw(np.stack(videos))
                cmp = compare_videos(fake, real)
                cell.update(psnr=cmp["psnr_db"], ssim=cmp["ssim"],
                            fd=ttfd(features, fake, real) if len(videos) >= 2 else None)
        cell["training"] = training_record(paths[name])
        cell["checkpoint"] = str(config.repo_relative(paths[name]))
        table[name] = cell
    bar.close()
    return {"variants": table, "episodes": len(ind), "ood_episodes": len(ood), "sampler_steps": steps,
            "prompt": "deictic", "in_distribution_seeds": [int(e.seed) for e in ind],
            "ood_seeds": [int(e.seed) for e in ood], "expert_failures": failed_ind + failed_ood,
            "seconds_per_plan": (time.perf_counter() - t0) / max(1, len(variants) * (len(ind) + len(ood))),
            "profile": config.profile_name(), "verdicts": verdicts}


def merge(old: dict | None, new: dict) -> dict:
    """``new`` with the variants of ``old`` it did not measure, when both used the same scenes."""
    if not same_scenes(old, new):
        return new
    out = dict(new)
    out["variants"] = {**{k: c for k, c in old["variants"].items() if k not in new["variants"]}, **new["variants"]}
    out["verdicts"] = {**{k: c for k, c in old.get("verdicts", {}).items() if k not in new["variants"]},
                       **new["verdicts"]}
    return out


def report(res: dict) -> str:
    def f(x, spec="5.2f"):
        return "  -  " if x is None else format(x, spec)

    lines = [f"bench ablations: {res['episodes']} in-distribution + {res['ood_episodes']} OOD scenes, "
             f"deictic prompt and the recorded gesture, {res['sampler_steps']} sampler steps",
             "variant          in-dist  OOD    PSNR   SSIM   FD"]
    for name, c in res["variants"].items():
        lines.append(f"{name:15s}  {f(c['in_distribution']['deictic'])}  {f(c['ood']['deictic'])}  "
                     f"{f(c['psnr'], '5.2f')}  {f(c['ssim'], '5.3f')}  {f(c['fd'], '5.2f')}")
    return "\n".join(lines)


def main(argv=None) -> int:
    from ttlib.bench.vdm import _range
    from ttlib.vdm.ablations import VARIANTS

    ap = argparse.ArgumentParser(prog="python -m ttlib bench ablations", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--variants", default=",".join(VARIANTS), help=f"default: {','.join(VARIANTS)}")
    ap.add_argument("--episodes", type=int, default=16, help="scenes per test set (default 16)")
    ap.add_argument("--seeds", help="scenes A:B (in distribution, and OOD from the same seeds)")
    ap.add_argument("--ood-seeds", help="OOD scenes C:D from their own range")
    ap.add_argument("--steps", type=int, help="Heun steps per plan (default: the profile's)")
    ap.add_argument("--json", help="write (or fill) this result file")
    ap.add_argument("--no-progress", action="store_true")
    args = ap.parse_args(argv)
    if args.episodes < 1:
        ap.error("--episodes must be >= 1")
    names = [x.strip() for x in args.variants.split(",") if x.strip()]
    try:
        res = run(names, args.episodes, _range(args.seeds), _range(args.ood_seeds), args.steps,
                  progress=not args.no_progress)
    except (FileNotFoundError, ValueError) as err:
        print(f"bench ablations: {err}", file=sys.stderr)
        return 2
    if args.json:
        res = merge(earlier_result(args.json), res)
        write_json(args.json, res)
    print(report(res))
    return 0


if __name__ == "__main__":
    sys.exit(main())
