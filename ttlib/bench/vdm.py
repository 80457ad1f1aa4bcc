"""Benchmark of the video model (notebook 02): reconstructions, imagined plans against the real
ones, and whether the plans do what was asked.

``python -m ttlib bench vdm [--episodes N] [--seeds A:B] [--ood-seeds C:D] [--steps S] [--rows R,..] [--json FILE]``

Scenes: the first N seeds of the test range (in distribution) and of the OOD test range, unless
``--seeds`` / ``--ood-seeds`` say otherwise; each scene's expert demonstration is recorded here, in
this process, and is the ground truth (a seed whose expert fails is skipped and listed).

* ``autoencoder_psnr``: encode -> decode of every 4th frame of the in-distribution test episodes.
* ``variants``: PSNR, SSIM and TTFD (the course's Frechet distance, never comparable to published
  FVD) of each model's plans against the ground-truth clips, in-distribution scenes, regular
  prompts (stage 0, V, V+L, and V+G and V+L+G where their branches are shipped: they get the
  scene's recorded gesture points); ``copy_first_frame`` repeats the live frame T times (a model that imagines nothing).
  ``ssim_still`` / ``ssim_moving``: the SSIM of frames 1..T-1 on the windows where the expert's
  clip changed nothing / something (``ttlib.eval.video.ssim_by_region``): copying scores 1 on the
  first, so they show where a plan wins or loses SSIM against it.
* ``judge``: the alignment judge validated on the ground truth (``gt_aligned``) and on videos
  paired with another episode's intent (``mismatched_aligned``).
* ``alignment``: the share of plans the judge calls aligned, per model, test set and prompt kind.
  Models without a prompt (stage 0, V) make one plan per scene, reported under both prompt keys.
* ``keep_still``: the static-camera prior every plan above was decoded with (``generate``'s
  ``keep_still``, the profile's ``vdm.sampler.keep_still``; None: off), and
  ``VL_without_keep_still``: the V+L plans of ``variants`` and of the in-distribution regular
  alignment decoded without it, from the same seeds, so that what the prior adds is on record.
* ``VL_minus_copy``: V+L's SSIM and PSNR minus copying's, scene by scene, with a 95 %
  bootstrap interval over the scenes (``ttlib.eval.rates.paired_mean_difference``): is a small gap
  a gap? ``per_scene``: each variant's SSIM and PSNR on each in-distribution scene, by seed.
* ``alignment_by_twin``: per model, the in-distribution regular plans aligned where the
  named block has a colour twin (the same colour, the other shape) and where it has none.
* ``seconds_per_plan``: one V+L plan (``--steps`` Heun steps with guidance), the mean over the
  in-distribution scenes' regular-prompt plans, on this machine.

``--rows`` measures some of the models only. With ``--json`` naming an earlier result of the same
scenes and sampler steps, the rows measured there and not here are kept (and V+L's own figures,
``seconds_per_plan``, ``VL_minus_copy``, ``VL_without_keep_still``, where V+L is not measured
again), so a newly trained row joins the table without re-planning the others; ``filled_from``
lists the rows kept.
"""
from __future__ import annotations

import argparse
import os
import sys
import time

import numpy as np
import torch

from ttlib.bench import earlier_result, same_scenes, write_json

VARIANTS = ("stage0", "V", "VL")
GESTURE_VARIANTS = ("VG", "VLG")   # measured too where their checkpoints are shipped
CHECKPOINTS = {"stage0": "vdm_stage0", "V": "vdm_V", "VL": "vdm_VL", "VG": "vdm_VG", "VLG": "vdm_VLG"}
ROWS = VARIANTS + GESTURE_VARIANTS
VL_FIGURES = ("seconds_per_plan", "VL_minus_copy", "VL_without_keep_still")   # made from V+L's plans


def record_scenes(seeds: list[int], ood: bool, progress: bool = True):
    """The expert's episodes of these seeds (in this process); returns (episodes, failed seeds)."""
    from tqdm.auto import tqdm

    from ttlib import config
    from ttlib.sim.demo import run_expert_episode
    from ttlib.sim.world import World

    world = World(image_hw=config.profile().sim.image_hw)
    eps, failed = [], []
    try:
        for s in tqdm(seeds, desc=f"ground truth ({'OOD' if ood else 'in-dist'})", disable=not progress,
                      leave=False):
            ep, failure = run_expert_episode(world, s, ood=ood)
            (failed.append([s, failure]) if failure else eps.append(ep))
    finally:
        world.close()
    return eps, failed


def plans_for(model, ae, episodes, prompt_field: str | None, steps: int, progress: bool = True,
              latents: list | None = None):
    """One plan per episode (T, H, W, 3) uint8, stacked (N, T, H, W, 3); each plan's sampled
    latents are appended to ``latents`` where one is given (to decode them another way)."""
    from tqdm.auto import tqdm

    out = []
    for ep in tqdm(episodes, desc=f"plans {model.mode} {prompt_field or ''}", disable=not progress,
                   leave=False):
        prompt = getattr(ep, prompt_field) if prompt_field else None
        plan, z = plan_for(model, ae, ep, prompt, recorded_gesture(ep), steps, return_latents=True)
        out.append(plan)
        if latents is not None:
            latents.append(z)
    return np.stack(out)


def recorded_gesture(ep) -> tuple:
    """The gesture a user would give for an episode's own task: (pick_px, place_px)."""
    return tuple(ep.gesture["pick_px"]), tuple(ep.gesture["place_px"])


def plan_for(model, ae, ep, prompt, gesture, steps: int, return_latents: bool = False):
    """One plan from an episode's first frame, seeded by its seed: the prompt reaches a V+L model
    only, the gesture a gesture model only."""
    from ttlib.vdm.sampling import generate

    return generate(ep.frames[0], prompt if model.mode == "VL" else None, steps=steps, seed=int(ep.seed),
                    model=model, autoencoder=ae, return_latents=return_latents,
                    gesture=gesture if "gesture_branch" in model.settings else None)


def _chw(videos: np.ndarray) -> torch.Tensor:
    return torch.from_numpy(videos).permute(0, 1, 4, 2, 3).contiguous()


def aligned_flags(videos: np.ndarray, episodes) -> np.ndarray:
    """(N,) bool: the judge's verdict on each plan against its episode's intent."""
    from ttlib.eval.alignment import intent_of, judge

    return np.array([judge(v, intent_of(ep)).aligned for v, ep in zip(videos, episodes)], dtype=bool)


def _mean(flags: np.ndarray) -> float:
    return float(flags.mean()) if len(flags) else float("nan")


def aligned_rate(videos: np.ndarray, episodes) -> float:
    return _mean(aligned_flags(videos, episodes))


def run(episodes: int, seeds=None, ood_seeds=None, steps: int | None = None,
        progress: bool = True, rows=None) -> dict:
    """The benchmark on ``episodes`` scenes a set; ``rows``: which models (default: stage 0, V, V+L,
    and the gesture models whose branches are shipped)."""
    from ttlib import config
    from ttlib.bench import cpu_times, steal_fraction
    from ttlib.eval.alignment import names_a_colour_twin, validate_judge
    from ttlib.eval.video import compare_videos, ssim_by_region, ttfd
    from ttlib.vdm.autoencoder import reconstruction_psnr
    from ttlib.eval.alignment import subsample
    from ttlib.vdm.features import load_feature_net
    from ttlib.vdm.sampling import checkpoint_path, default_autoencoder, default_model
    from ttlib.vdm.training import episode_frames

    cpu_start = cpu_times()
    v = config.profile_dict()["vdm"]
    steps = steps or v["sampler"]["steps"]
    if rows is None:
        rows = VARIANTS + tuple(k for k in GESTURE_VARIANTS
                                if (config.DATA_SAMPLES / "checkpoints" / CHECKPOINTS[k] / "checkpoint.pt").exists())
    unknown = [k for k in rows if k not in ROWS]
    if unknown:
        raise ValueError(f"unknown rows {unknown}: choose from {', '.join(ROWS)}")
    rows = tuple(k for k in ROWS if k in rows)   # the table's order
    paths = {k: checkpoint_path(CHECKPOINTS[k]) for k in rows}   # fail early, with the stage
    feat_path = checkpoint_path("vdm_features")
    ae = default_autoencoder()
    models = {k: default_model(CHECKPOINTS[k]) for k in rows}
    features = load_feature_net(feat_path)

    ind_seeds = list(seeds or range(*config.seed_range("test")))[:episodes]
    ood_list = list(ood_seeds or range(*config.seed_range("ood_test")))[:episodes]
    ind, failed_ind = record_scenes(ind_seeds, False, progress)
    ood, failed_ood = record_scenes(ood_list, True, progress)
    T = v["frames"]
    gt = {"in_distribution": np.stack([subsample(e.frames, T) for e in ind]),
          "ood": np.stack([subsample(e.frames, T) for e in ood])}

    result = {"autoencoder_psnr": reconstruction_psnr(ae, episode_frames(ind, 4)), "seconds_per_plan": None}
    t0 = time.perf_counter()
    plans = {"copy_first_frame": {"in_distribution": {"none": np.repeat(gt["in_distribution"][:, :1], T, 1)},
                                  "ood": {"none": np.repeat(gt["ood"][:, :1], T, 1)}}}
    n_plans = 0
    vl_latents = []   # the in-distribution regular V+L plans' latents, decoded plainly below
    for k in rows:
        plans[k] = {}
        for name, eps in (("in_distribution", ind), ("ood", ood)):
            kinds = ("prompt", "deictic_prompt") if models[k].mode == "VL" else (None,)
            plans[k][name] = {}
            for kind in kinds:
                t1 = time.perf_counter()
                main = (k, name, kind) == ("VL", "in_distribution", "prompt")
                plans[k][name][kind or "none"] = plans_for(models[k], ae, eps, kind, steps, progress,
                                                           vl_latents if main else None)
                if main:   # the V+L plans' mean
                    result["seconds_per_plan"] = (time.perf_counter() - t1) / len(eps)
            n_plans += len(kinds) * len(eps)
    gen_seconds = time.perf_counter() - t0

    real = _chw(gt["in_distribution"])
    variants, per_scene = {}, {}
    for k in ("copy_first_frame", *rows):
        p = plans[k]["in_distribution"]
        videos = p.get("prompt", p.get("none"))
        cmp = compare_videos(_chw(videos), real)
        fd = ttfd(features, _chw(videos), real) if len(videos) >= 2 else None   # a covariance needs 2
        split = ssim_by_region(_chw(videos), real)   # where SSIM is won or lost
        variants[k] = {"psnr": cmp["psnr_db"], "ssim": cmp["ssim"], "fd": fd,
                       "ssim_still": split["still"], "ssim_moving": split["moving"]}
        per_scene[k] = cmp
    result["variants"] = variants
    if len(ind) >= 2 and "VL" in rows:   # V+L against copying, scene by scene: level, ahead or behind?
        result["VL_minus_copy"] = minus_copy(per_scene["VL"], per_scene["copy_first_frame"])
    from ttlib.eval.video import PSNR_CAP_DB

    result["per_scene"] = {"seeds": [int(e.seed) for e in ind],
                           **{k: {m: np.minimum(c[f"{m}_per_video"], PSNR_CAP_DB).tolist()
                                  for m in ("ssim", "psnr_db")} for k, c in per_scene.items()}}
    result["judge"] = validate_judge(ind + ood, frames_per_video=T)
    alignment, by_twin = {}, {}
    # the in-distribution regular plans split by whether the named block has a colour
    # twin (the same colour, the other shape), the scenes only the shape word grounds
    twin = np.array([names_a_colour_twin(ep) for ep in ind], dtype=bool)
    for k in ("copy_first_frame", *rows):
        alignment[k] = {}
        for name, eps in (("in_distribution", ind), ("ood", ood)):
            p = plans[k][name]
            reg = aligned_flags(p.get("prompt", p.get("none")), eps)
            dei = aligned_flags(p.get("deictic_prompt", p.get("none")), eps)
            alignment[k][name] = {"regular": _mean(reg), "deictic": _mean(dei)}
            if name == "in_distribution" and k in rows:
                by_twin[k] = {key: {"aligned": int(reg[twin == want].sum()), "plans": int((twin == want).sum())}
                              for key, want in (("twin", True), ("no_twin", False))}
    result["alignment"] = alignment
    result["alignment_by_twin"] = by_twin
    from ttlib.vdm.sampling import check_first_frame, decode_plan, still_settings

    result["keep_still"] = still_settings(None)
    if result["keep_still"] is not None and "VL" in rows:   # the same V+L plans, without the prior
        hw = ae.cfg.image_hw
        videos = np.stack([decode_plan(z, check_first_frame(ep.frames[0], hw), ae, None)
                           for z, ep in zip(vl_latents, ind)])
        cmp = compare_videos(_chw(videos), real)
        split = ssim_by_region(_chw(videos), real)
        result["VL_without_keep_still"] = {
            "psnr": cmp["psnr_db"], "ssim": cmp["ssim"],
            "fd": ttfd(features, _chw(videos), real) if len(videos) >= 2 else None,
            "ssim_still": split["still"], "ssim_moving": split["moving"],
            "aligned_in_distribution_regular": aligned_rate(videos, ind)}
    try:
        load = os.getloadavg()[0]
    except OSError:
        load = None
    result.update({"episodes": len(ind), "ood_episodes": len(ood), "sampler_steps": steps,
                   "in_distribution_seeds": [int(e.seed) for e in ind], "ood_seeds": [int(e.seed) for e in ood],
                   "plans": n_plans, "generation_seconds": gen_seconds,
                   "expert_failures": failed_ind + failed_ood, "profile": config.profile_name(),
                   "checkpoints": {k: str(p) for k, p in paths.items()},
                   "torch_threads": torch.get_num_threads(), "load_average_1min_at_end": load,
                   "cpu_steal_fraction": steal_fraction(cpu_start)})
    return result


def merge(old: dict | None, new: dict) -> dict:
    """``new`` with the rows of ``old`` it did not measure, when both planned the same scenes."""
    if not same_scenes(old, new):
        return new
    kept = [r for r in old["variants"] if r in ROWS and r not in new["variants"]]
    out = dict(new)
    order = ("copy_first_frame",) + ROWS
    for key in ("variants", "alignment", "alignment_by_twin", "checkpoints"):
        both = {**{r: old.get(key, {})[r] for r in kept if r in old.get(key, {})}, **new.get(key, {})}
        out[key] = {r: both[r] for r in order if r in both}
    scenes = {**{r: old["per_scene"][r] for r in kept if r in old.get("per_scene", {})}, **new["per_scene"]}
    out["per_scene"] = {"seeds": new["per_scene"]["seeds"], **{r: scenes[r] for r in order if r in scenes}}
    if "VL" in kept:   # V+L's own figures come with its row
        out.update({k: old[k] for k in VL_FIGURES if old.get(k) is not None})
    out["filled_from"] = kept
    return out


def minus_copy(plans: dict, copy: dict) -> dict:
    """{"ssim": ..., "psnr_db": ...}: ``paired_mean_difference`` of two ``compare_videos`` results on
    the same scenes, plans minus copying; PSNR capped as in its mean (inf if identical)."""
    from ttlib.eval.rates import paired_mean_difference
    from ttlib.eval.video import PSNR_CAP_DB

    cap = lambda cmp, m: np.minimum(cmp[f"{m}_per_video"], PSNR_CAP_DB)  # noqa: E731
    return {m: paired_mean_difference(cap(plans, m), cap(copy, m)) for m in ("ssim", "psnr_db")}


def difference_line(label: str, metric: str, d: dict) -> str:
    """One printed line for a ``paired_mean_difference`` result."""
    return (f"{label}, {metric.split('_')[0].upper()} per scene: {d['difference']:+.4f} "
            f"[{d['low']:+.4f}, {d['high']:+.4f}] (95 % bootstrap), ahead on "
            f"{d['scenes_ahead']} of {d['scenes']} scenes (sign test p = {d['sign_test_p']:.3f})")


def report(res: dict) -> str:
    lines = [f"autoencoder PSNR {res['autoencoder_psnr']:.2f} dB (held-out frames)",
             (f"one V+L plan: {res['seconds_per_plan']:.2f} s ({res['sampler_steps']} Heun steps, guidance)"
              if res.get("seconds_per_plan") else "V+L not measured in this run"),
             "", "| plans vs ground truth | PSNR (dB) | SSIM | TTFD | SSIM where nothing moved / where something did |",
             "|---|---|---|---|---|"]
    for k, m in res["variants"].items():
        fd = "n/a" if m["fd"] is None else f"{m['fd']:.3f}"
        split = (f"{m['ssim_still']:.3f} / {m['ssim_moving']:.3f}" if "ssim_still" in m else "n/a")
        lines.append(f"| {k} | {m['psnr']:.2f} | {m['ssim']:.3f} | {fd} | {split} |")
    if res.get("VL_without_keep_still"):
        m, k = res["VL_without_keep_still"], res["keep_still"]
        fd = "n/a" if m["fd"] is None else f"{m['fd']:.3f}"
        lines.append(f"| VL without keep_still | {m['psnr']:.2f} | {m['ssim']:.3f} | {fd} | "
                     f"{m['ssim_still']:.3f} / {m['ssim_moving']:.3f} |")
        lines.append(f"\nplans decoded with keep_still kappa {k['kappa']:g}, tau {k['tau']}; without it "
                     f"V+L aligns {m['aligned_in_distribution_regular']:.2f} in-dist regular")
    if res.get("VL_minus_copy"):
        for m, d in res["VL_minus_copy"].items():
            lines.append(difference_line("VL minus copy_first_frame", m, d))
    j = res["judge"]
    lines += ["", f"judge: ground truth aligned {j['gt_aligned']:.3f} (target >= 0.98), "
                  f"mismatched aligned {j['mismatched_aligned']:.3f} (target <= 0.05)", "",
              "| aligned with the intent | in-dist regular | in-dist deictic | OOD regular | OOD deictic |",
              "|---|---|---|---|---|"]
    for k, a in res["alignment"].items():
        i, o = a["in_distribution"], a["ood"]
        lines.append(f"| {k} | {i['regular']:.2f} | {i['deictic']:.2f} | {o['regular']:.2f} | {o['deictic']:.2f} |")
    if res.get("alignment_by_twin"):
        lines.append("in-dist regular, aligned where the named block has a colour twin / where it has none:")
        for k, a in res["alignment_by_twin"].items():
            t, n = a["twin"], a["no_twin"]
            lines.append(f"  {k}: {t['aligned']} / {t['plans']} and {n['aligned']} / {n['plans']}")
    lines.append(f"\n{res['episodes']} + {res['ood_episodes']} scenes, {res['plans']} plans in "
                 f"{res['generation_seconds']:.0f} s")
    return "\n".join(lines)


def _range(text: str | None):
    if text is None:
        return None
    from ttlib.config import parse_seeds

    return parse_seeds(text)


def main(argv=None) -> int:
    from ttlib import config

    ap = argparse.ArgumentParser(prog="python -m ttlib bench vdm", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--episodes", type=int, default=config.profile_dict()["vdm"].get("bench_episodes", 10),
                    help="scenes per test set (default: the profile's)")
    ap.add_argument("--seeds", help="in-distribution scenes A:B (default: the test range)")
    ap.add_argument("--ood-seeds", help="OOD scenes C:D (default: the OOD test range)")
    ap.add_argument("--steps", type=int, help="Heun steps per plan (default: the profile's, 25)")
    ap.add_argument("--rows", help=f"which models, comma-separated (default: {','.join(VARIANTS)} and the "
                                   f"shipped gesture models; any of {','.join(ROWS)})")
    ap.add_argument("--json", help="write the result to this file (an earlier result of the same scenes "
                                   "keeps the rows not measured here)")
    ap.add_argument("--no-progress", action="store_true")
    args = ap.parse_args(argv)
    if args.episodes < 1:
        ap.error("--episodes must be >= 1")
    rows = None if args.rows is None else [r.strip() for r in args.rows.split(",") if r.strip()]
    try:
        res = run(args.episodes, _range(args.seeds), _range(args.ood_seeds), args.steps,
                  progress=not args.no_progress, rows=rows)
    except (FileNotFoundError, ValueError) as err:
        print(f"bench vdm: {err}", file=sys.stderr)
        return 2
    if args.json:
        res = merge(earlier_result(args.json), res)
    print(report(res))
    if args.json:
        write_json(args.json, res)
    return 0


if __name__ == "__main__":
    sys.exit(main())
