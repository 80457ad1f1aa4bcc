"""Benchmark of closed-loop rollouts: the paper's Table 3 (pick / place, in distribution / OOD).

``python -m ttlib bench rollouts --methods M[,M...] [--ablation n-goals,temporal-noise] [--episodes N]
[--seeds A:B] [--ood-seeds C:D] [--workers W] [--yaw-control head|chunk] [--plan-cache DIR]
[--json FILE] [--checkpoints DIR]``

Methods: ``expert``, ``diva-oracle``, ``act-v``, ``act-vl``, ``act-vlg``, and DiVA on a video
model's plan, ``video-vl`` (the regular prompt), ``video-vg`` (the scene's gesture points, no text),
``video-vlg`` (the deictic prompt and the gesture points) and ``avdc-like`` (the regular prompt, on
the AVDC-like pixel-space baseline of ttlib.vdm.pixel), see ttlib.eval.rollout.

``--ablation n-goals`` adds a row per DiVA variant of ttlib.policy.ablations (N = 1, 2, 4, 8 goal
frames; ``temporal-noise``: N = 8 with and without temporal noise), each trained at one budget and
rolled out on the V+L+G model's plans (the deictic prompt, the scene's gesture), rows
``diva-<variant>``. The plans are made once and kept in runs/plans, so every variant acts on the
same plans (a cached plan's ``seconds_per_plan`` is the time to read it back).

Seeds. By default the in-distribution scenes are the first N seeds of ``config.seed_range("test")``
and the OOD scenes the first N of ``config.seed_range("ood_test")`` (OOD by their range, four
identical blocks). ``--seeds A:B`` gives both test sets from one range, as ``bench sim`` does: the
first N seeds of A:B once as in-distribution scenes (``ood=False``) and once as OOD scenes
(``ood=True``: the same seeds, the same layouts wherever the OOD task needs no resampling).
``--ood-seeds C:D`` takes the OOD scenes from their own range instead. Every method runs on the same
scenes, and every seed counts: a scene whose expert demonstration fails still counts for
diva-oracle (its plan is that demonstration; ``demo_failures`` lists them).

Yaw control. A policy with a grasp-yaw head turns the hand either towards the yaw the head reads
at the first query ("head") or as its action chunks say ("chunk"). Each row runs with the one the
profile chose for it on validation seeds (``policy.yaw_control``, by method or by policy kind);
``--yaw-control`` overrides it for every row, which is how the choice is made, and each row records
the one it ran with (``yaw_control``). ``--plan-cache DIR`` keeps the video rows' plans, so a second
setting acts on the very same plans.

Checkpoints: ``DIR/<name>/checkpoint.pt`` with names diva, act_v, act_vl, act_vlg, diva_plans (the
DiVA the video rows act with, ttlib.eval.rollout.POLICY_CHECKPOINT), and the video
models vdm_VL, vdm_VG (beside vdm_V), vdm_VLG, vdm_autoencoder and avdc_like; by default DIR is
``data_samples/checkpoints``. A missing one is an error that names the reproduce stage making it,
reported before anything runs.

JSON::

    {"rows": {method: {"in_distribution": {"pick": p, "place": p, "episodes": n},
                       "ood": {...}, "seconds_per_episode": s, "wall_seconds": w, "workers": W, ...}},
     "seconds_per_episode": s, ...}

With ``--json FILE``, a row this run did not measure stays in FILE when FILE holds the same scenes
and step limit (``filled_from`` names them): a newly trained method joins the others' table.

``place`` is the paper's overall success (pick and place). ``seconds_per_episode`` is the mean time
one worker spends on one episode (the expert demonstration of diva-oracle / act-vlg included, and a
video method's plan), so with W workers a method takes about N * 2 * s / W seconds.
``seconds_per_plan`` is a video method's mean plan time and ``rollout_seconds_per_episode`` the rest
of the episode (None / the whole episode for methods without a plan). ``plans_aligned``: the share
of plans the alignment judge passes against the scene's own task, per test set and overall
(None for methods without an imagined plan); ``plan_judge`` splits the episodes by the verdict and
the outcome (``aligned_failed``: the policy missed a good plan; ``misaligned_succeeded``: it
succeeded on a plan the judge rejects), with the seeds of both.
"""
from __future__ import annotations

import argparse
import os
import sys
import time

from ttlib.bench import earlier_result, write_json

BENCH_METHODS = ("expert", "diva-oracle", "act-v", "act-vl", "act-vlg", "video-vl", "video-vg",
                 "video-vlg", "avdc-like")
LABELS = {"expert": "Scripted expert (upper bound)", "act-v": "ACT (V.: Vision-only)",
          "act-vl": "ACT (V.+Lang.)", "act-vlg": "ACT (V.+Lang.+Gesture)",
          "diva-oracle": "DiVA on oracle plans (GT video)", "video-vl": "Video (V.+Lang.) + DiVA",
          "video-vg": "Video (V.+Gesture) + DiVA", "video-vlg": "Video (V.+Lang.+Gesture) + DiVA",
          "avdc-like": "AVDC-like + DiVA"}


def label(row: str) -> str:
    """A row's name in the tables: the paper's for a method, the variant's for a DiVA ablation."""
    if row.startswith("diva-") and row not in LABELS:
        return f"DiVA {row[len('diva-'):]} on V+L+G plans"
    return LABELS.get(row, row)


def parse_methods(text: str) -> list[str]:
    """``"expert,act-v"`` -> a list of known benchmark methods (ValueError naming the unknown ones)."""
    methods = [m.strip() for m in text.split(",") if m.strip()]
    unknown = [m for m in methods if m not in BENCH_METHODS]
    if not methods or unknown:
        raise ValueError(f"unknown methods {unknown or text!r}; choose from {','.join(BENCH_METHODS)}")
    return list(dict.fromkeys(methods))


def choose_seeds(episodes: int, seeds: range | None = None, ood_seeds: range | None = None):
    """(seeds, ood flags) of both test sets, in-distribution first (see the module docstring)."""
    from ttlib import config

    def first(r, n):
        chosen = list(r)[:n]
        if len(chosen) < n:
            raise ValueError(f"the seed range {r.start}:{r.stop} holds {len(chosen)} seeds, "
                             f"fewer than --episodes {n}")
        return chosen

    if seeds is None:
        ind = first(range(*config.seed_range("test")), episodes)
        ood = first(ood_seeds or range(*config.seed_range("ood_test")), episodes)
    else:
        ind = first(seeds, episodes)
        ood = first(ood_seeds, episodes) if ood_seeds is not None else ind
    return ind + ood, [False] * len(ind) + [True] * len(ood)


def method_row(results: list[dict], wall: float) -> dict:
    """One row of the table: rates per test set, timing, and what went wrong where."""
    from ttlib.eval.failures import failure_counts
    from ttlib.eval.rollout import summarize

    ind = [r for r in results if not r["ood"]]
    ood = [r for r in results if r["ood"]]
    n = max(len(results), 1)
    planned = [r for r in results if r.get("plan_seconds") is not None]
    plan_s = sum(r["plan_seconds"] for r in planned) / len(planned) if planned else None
    return {"in_distribution": summarize(ind), "ood": summarize(ood),
            "seconds_per_episode": sum(r["seconds"] for r in results) / n,
            "demo_seconds_per_episode": sum(r["demo_seconds"] for r in results) / n,
            "policy_seconds_per_episode": sum(r["policy_seconds"] for r in results) / n,
            "seconds_per_plan": plan_s,
            "rollout_seconds_per_episode": sum(r["seconds"] - (r.get("plan_seconds") or 0.0)
                                               for r in results) / n,
            "plans_aligned": plans_aligned(results),
            "plan_judge": {"in_distribution": plan_judge(ind), "ood": plan_judge(ood)},
            "mean_steps": sum(r["steps"] for r in results) / n, "wall_seconds": wall,
            "yaw_control": results[0].get("yaw_control") if results else None,
            "failure_modes": {"in_distribution": failure_counts(ind), "ood": failure_counts(ood)},
            "policy_failures": sorted([r["seed"], r["ood"], r["reason"]] for r in results
                                      if r["reason"].startswith(("policy failed", "no gesture",
                                                                 "simulator crashed"))),
            "demo_failures": sorted([r["seed"], r["ood"], r["demo_failure"]] for r in results
                                    if r["demo_failure"])}


def _judged(results: list[dict]) -> list[dict]:
    return [r for r in results if r.get("plan_aligned") is not None]


def plans_aligned(results: list[dict]) -> dict | None:
    """The judge's share of aligned plans, overall and per test set (None: no judged plans)."""
    judged = _judged(results)
    if not judged:
        return None

    def share(rs):
        return sum(r["plan_aligned"] for r in rs) / len(rs) if rs else None

    return {"all": share(judged), "in_distribution": share([r for r in judged if not r["ood"]]),
            "ood": share([r for r in judged if r["ood"]]), "plans": len(judged)}


def plan_judge(results: list[dict]) -> dict | None:
    """Episodes by the plan's verdict and the outcome (success = pick and place), with the seeds
    of the two off-diagonal cells: a good plan the policy missed, a rejected plan that worked."""
    judged = _judged(results)
    if not judged:
        return None
    cell = {(True, False): "aligned_failed", (True, True): "aligned_succeeded",
            (False, True): "misaligned_succeeded", (False, False): "misaligned_failed"}
    out = {name: 0 for name in cell.values()}
    seeds = {"aligned_failed": [], "misaligned_succeeded": []}
    for r in judged:
        name = cell[(bool(r["plan_aligned"]), bool(r["success"]))]
        out[name] += 1
        if name in seeds:
            seeds[name].append(int(r["seed"]))
    out["seeds"] = seeds
    return out


ABLATION_METHOD = "video-vlg"   # the DiVA ablations act on the V+L+G model's plans


def ablation_rows(studies: list[str]) -> dict[str, str]:
    """``{"diva-<variant>": variant}`` for the variants the named ablations compare, in order."""
    from ttlib.policy.ablations import study_variants

    rows = {}
    for study in studies:
        for v in study_variants(study):
            rows[f"diva-{v}"] = v
    return rows


def run(methods: list[str], episodes: int, seeds=None, ood_seeds=None, workers: int = 2,
        checkpoints_dir=None, progress: bool = True, max_steps: int | None = None,
        ablation: list[str] | None = None, yaw_control: str | None = None, plan_cache=None) -> dict:
    """Run every method (and every DiVA variant of the named ablations) on both test sets;
    returns the JSON result. ``yaw_control`` ("head" / "chunk") overrides every policy row's
    (the expert's row has none); ``plan_cache`` (a folder) keeps each video row's plans there and
    reads them back on a later run (its ``seconds_per_plan`` is then the read's)."""
    from ttlib.bench import cpu_times, steal_fraction
    from ttlib import config
    from ttlib.eval.rollout import VIDEO_MODEL, VideoPlanner, resolve_checkpoint, run_rollouts
    from ttlib.policy import ablations

    ckpts, planners, runs = {}, {}, {}
    for m in methods:                       # every checkpoint is checked before anything runs
        ckpts[m] = resolve_checkpoint(m, checkpoints_dir=checkpoints_dir)     # None for the expert
        if m in VIDEO_MODEL:
            planners[m] = VideoPlanner(VIDEO_MODEL[m], checkpoints_dir, cache_dir=plan_cache)
        runs[m] = m
    variants = ablation_rows(ablation or [])
    if variants:
        shared = VideoPlanner(VIDEO_MODEL[ABLATION_METHOD], checkpoints_dir, cache_dir=config.RUNS / "plans")
        for row, v in variants.items():
            ckpts[row], planners[row], runs[row] = ablations.checkpoint(v), shared, ABLATION_METHOD
    if not runs:
        raise ValueError("nothing to run: give --methods, --ablation or both")
    all_seeds, flags = choose_seeds(episodes, seeds, ood_seeds)
    rows, t_all, eps, cpu_start = {}, time.perf_counter(), [], cpu_times()
    for m, method in runs.items():
        t0 = time.perf_counter()
        results = run_rollouts(method, all_seeds, flags, workers=workers, checkpoint=ckpts[m],
                               progress=progress, max_steps=max_steps, planner=planners.get(m),
                               yaw_control=None if method == "expert" else yaw_control)
        rows[m] = {**method_row(results, time.perf_counter() - t0), "workers": int(workers)}
        if m in planners:   # a row on cached plans times reading them back, not making them
            rows[m]["plan_cache"] = None if plan_cache is None else str(config.repo_relative(plan_cache))
        if m in variants:
            rows[m]["variant"] = {"name": variants[m], **ablations.VARIANTS[variants[m]]}
        eps += results
    try:
        load = os.getloadavg()[0]
    except OSError:
        load = None
    return {"rows": rows, "seconds_per_episode": sum(r["seconds"] for r in eps) / max(len(eps), 1),
            "wall_seconds": time.perf_counter() - t_all, "workers": int(workers),
            "episodes_per_set": int(episodes), "max_steps": int(max_steps or config.profile().rollout.max_steps),
            "in_distribution_seeds": _span([s for s, f in zip(all_seeds, flags) if not f]),
            "ood_seeds": _span([s for s, f in zip(all_seeds, flags) if f]),
            "checkpoints": {m: None if p is None else str(p) for m, p in ckpts.items()},
            "video_checkpoints": {m: [str(p) for p in pl.paths if p is not None] for m, pl in planners.items()},
            "ablation": {study: [f"diva-{v}" for v in ablations.study_variants(study)]
                         for study in ablation or []},
            "profile": config.profile_name(), "cpu_count": os.cpu_count(),
            "load_average_1min_at_end": load,
            "cpu_steal_fraction": steal_fraction(cpu_start)}


def merge(old: dict | None, new: dict) -> dict:
    """``new`` with the rows of ``old`` it did not run, when both rolled out on the same scenes
    with the same step limit (so a newly trained method joins the table of the others); the
    whole-run fields (time, load) are ``new``'s, and ``filled_from`` names the kept rows."""
    if old is None or any(old.get(k) != new[k] for k in ("in_distribution_seeds", "ood_seeds", "max_steps")):
        return new
    kept = [m for m in old["rows"] if m not in new["rows"]]
    order = {m: i for i, m in enumerate(BENCH_METHODS)}   # the paper's order, ablation rows last
    out = dict(new)
    out["rows"] = dict(sorted({**{m: old["rows"][m] for m in kept}, **new["rows"]}.items(),
                              key=lambda kv: order.get(kv[0], len(order))))
    for key in ("checkpoints", "video_checkpoints"):
        out[key] = {**{m: v for m, v in (old.get(key) or {}).items() if m in kept}, **new[key]}
    out["filled_from"] = kept
    return out


def _span(seeds: list[int]) -> str:
    return f"{min(seeds)}:{max(seeds) + 1}" if seeds else ""


def table(res: dict) -> str:
    """The result as the paper's Table 3: success rates in percent, in-distribution / OOD."""
    lines = ["| Goal-conditioning | Pick (%) | Place (%) | episodes | s / episode |", "|---|---|---|---|---|"]
    for m, row in res["rows"].items():
        a, b = row["in_distribution"], row["ood"]
        lines.append(f"| {label(m)} | {100 * a['pick']:.0f}/{100 * b['pick']:.0f} | "
                     f"{100 * a['place']:.0f}/{100 * b['place']:.0f} | {a['episodes']}/{b['episodes']} | "
                     f"{row['seconds_per_episode']:.1f} |")
    lines.append("")
    # a merged table's rows come from several runs: each row keeps its own time (one worker's mean)
    lines.append(f"in-distribution / OOD; place = pick and place; s / episode: one worker's mean. This run: "
                 f"{res['workers']} workers, {res['wall_seconds']:.0f} s in all")
    return "\n".join(lines)


def plan_table(res: dict) -> str:
    """The rows with imagined plans: the judge's share, plan and rollout seconds, the judge split."""
    lines = ["| Planner | plans aligned (%) | s / plan | rollout s / episode | aligned, failed | "
             "misaligned, succeeded |", "|---|---|---|---|---|---|"]
    rows = [(m, row) for m, row in res["rows"].items() if row.get("plans_aligned")]
    if not rows:
        return ""

    def pct(v):
        return "-" if v is None else f"{100 * v:.0f}"

    for m, row in rows:
        a, j = row["plans_aligned"], row["plan_judge"]
        split = [(j["in_distribution"] or {}), (j["ood"] or {})]
        lines.append(f"| {label(m)} | {pct(a['in_distribution'])}/{pct(a['ood'])} | "
                     f"{row['seconds_per_plan']:.1f} | {row['rollout_seconds_per_episode']:.1f} | "
                     + " | ".join("/".join(str(s.get(k, 0)) for s in split)
                                  for k in ("aligned_failed", "misaligned_succeeded")) + " |")
    return "\n".join(lines)


def failure_table(res: dict) -> str:
    """How each method's failed episodes failed (ttlib.eval.failures), in-distribution / OOD."""
    from ttlib.eval.failures import MODES

    modes = [m for m in MODES if m != "success"]
    lines = ["| Failure mode | " + " | ".join(modes) + " |", "|---|" + "---|" * len(modes)]
    for m, row in res["rows"].items():
        f = row.get("failure_modes")
        if f:
            lines.append(f"| {label(m)} | " + " | ".join(
                f"{f['in_distribution'][k]}/{f['ood'][k]}" for k in modes) + " |")
    return "\n".join(lines)


def build_parser() -> argparse.ArgumentParser:
    from ttlib import config

    roll = config.profile().rollout
    ap = argparse.ArgumentParser(prog="python -m ttlib bench rollouts",
                                 description=__doc__.split("\n")[0])
    ap.add_argument("--methods", default="", help=f"comma-separated, of {','.join(BENCH_METHODS)}")
    ap.add_argument("--ablation", default="",
                    help="comma-separated DiVA ablations, of n-goals,temporal-noise: a row per variant "
                         "on the V+L+G model's plans")
    ap.add_argument("--episodes", type=int, default=roll.bench_episodes,
                    help="N: scenes per test set (in distribution and OOD each)")
    ap.add_argument("--seeds", default=None,
                    help="seed range A:B for both test sets (OOD: the same seeds with ood=True); "
                         "default: the test range, and the ood_test range for OOD")
    ap.add_argument("--ood-seeds", default=None, help="seed range C:D of the OOD scenes instead")
    ap.add_argument("--workers", type=int, default=roll.workers)
    ap.add_argument("--max-steps", type=int, default=None, help=f"default {roll.max_steps}")
    ap.add_argument("--json", default=None,
                    help="also write the result here; the rows of an earlier result of the same scenes "
                         "that this run did not measure are kept")
    ap.add_argument("--yaw-control", choices=("head", "chunk"), default=None,
                    help="how every policy row turns the hand (default: the profile's choice per row, "
                         "policy.yaw_control, chosen on validation seeds)")
    ap.add_argument("--plan-cache", default=None,
                    help="keep the video rows' plans in this folder and read them back on a later run "
                         "(for comparing settings on the same plans; seconds_per_plan is then the read)")
    ap.add_argument("--checkpoints", default=None,
                    help="folder holding <kind>/checkpoint.pt (default data_samples/checkpoints)")
    return ap


def main(argv=None) -> int:
    from ttlib import config

    ap = build_parser()
    args = ap.parse_args(argv)
    if args.episodes < 1 or args.workers < 1 or (args.max_steps is not None and args.max_steps < 1):
        ap.error("--episodes, --workers and --max-steps must be at least 1")
    try:
        methods = parse_methods(args.methods) if args.methods.strip() else []
        studies = [a.strip() for a in args.ablation.split(",") if a.strip()]
        seeds = config.parse_seeds(args.seeds) if args.seeds else None
        ood_seeds = config.parse_seeds(args.ood_seeds) if args.ood_seeds else None
        res = run(methods, args.episodes, seeds, ood_seeds, args.workers, args.checkpoints,
                  max_steps=args.max_steps, ablation=studies, yaw_control=args.yaw_control,
                  plan_cache=args.plan_cache)
    except (ValueError, FileNotFoundError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    print(table(res))
    print(failure_table(res))
    if plan_table(res):
        print(plan_table(res))
    for m, row in res["rows"].items():
        for seed, ood, why in row["policy_failures"]:
            print(f"  {m} {'OOD' if ood else 'in'} seed {seed}: {why}")
    if args.json:   # a row run again replaces its old one; the others of the same scenes stay
        write_json(args.json, merge(earlier_result(args.json), res))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
