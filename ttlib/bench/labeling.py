"""Benchmark of automatic gesture labeling: how close the automatic points come to the recorded ones.

``python -m ttlib bench labeling [--episodes N] [--seeds A:B] [--ood-seeds C:D] [--workers W]
[--data DIR] [--json FILE]``

Records N expert demonstrations from the test seeds A:B and N OOD ones from C:D (in memory, as the
recorder would: a seed whose expert run fails is skipped and the next one used), labels every one
with the course's shipped gripper detector and with the classical template-matching baseline, and
measures each kept label against the recorded points (``ttlib.labeling.evaluate``). ``--data DIR``
labels a recorded episode folder instead (its OOD episodes form the OOD set).

JSON::

    {"in_distribution": {"median_px": e, "p90_px": e, "yield": f, "episodes": n, "points": {...}, ...},
     "ood": {same}, "classical_baseline": {same, in distribution}, "classical_baseline_ood": {same},
     "alignment_auto_vs_recorded": {"auto": f, "recorded": f}, ...}

``median_px`` / ``p90_px`` are the worse of the two points (pick, place); ``points`` gives each,
and the landing point (the tracked resting place) against the block's resting centre.
``alignment_auto_vs_recorded`` is read from ``results/ablations.json`` (``bench ablations``: the
gesture branch trained on automatic labels beside the one trained on recorded labels, at one
budget; the in-distribution deictic plans, and under ``ood`` the OOD ones) when that holds both;
otherwise both are null with the reason.
"""
from __future__ import annotations

import argparse
import json
import multiprocessing as mp
import sys
import time
from pathlib import Path

from ttlib.bench import write_json

TEST_SEEDS_FROM = 2_100_000     # inside the test range; other benchmarks use 2000000-2000999
OOD_SEEDS_FROM = 3_100_000      # inside the ood_test range; the shipped sample uses 3000000-3000007
TARGETS = {"median_px": 1.5, "p90_px": 3.0, "yield_in_distribution": 0.90, "yield_ood": 0.85}


def alignment_entry(path=None) -> dict:
    """``alignment_auto_vs_recorded``: the deictic alignment of the branch trained on automatic
    labels (``auto_labels``) and of the one on recorded labels (``full``), both at the ablations'
    reduced budget, from ``bench ablations``' results/ablations.json; nulls and why before that."""
    from ttlib import config

    path = Path(path or config.REPO_ROOT / "results" / "ablations.json")
    rows = json.loads(path.read_text()).get("variants", {}) if path.exists() else {}
    if "auto_labels" in rows and "full" in rows:
        auto, rec = rows["auto_labels"], rows["full"]
        return {"auto": auto["in_distribution"]["deictic"], "recorded": rec["in_distribution"]["deictic"],
                "ood": {"auto": auto["ood"]["deictic"], "recorded": rec["ood"]["deictic"]},
                "prompt": "deictic", "source": str(config.repo_relative(path))}
    return {"auto": None, "recorded": None,
            "reason": ("not measured yet: `python -m ttlib bench ablations --variants full,auto_labels "
                       f"--json {config.repo_relative(path)}` after the reproduce stage "
                       "train_gesture_ablations")}


_DETECTORS = None


def _detectors(detector_path):
    global _DETECTORS
    if _DETECTORS is None or _DETECTORS[0] != detector_path:
        from ttlib.labeling.classical import load_template_detector
        from ttlib.labeling.detector import load_detector

        _DETECTORS = (detector_path, load_detector(detector_path), load_template_detector(detector_path))
    return _DETECTORS[1], _DETECTORS[2]


def _label_one(ep, detector_path) -> dict:
    from ttlib.labeling.evaluate import label_errors
    from ttlib.labeling.pipeline import label_episode

    learned, classical = _detectors(detector_path)
    out = {"seed": int(ep.seed), "ood": bool(ep.ood)}
    for name, det in (("learned", learned), ("classical", classical)):
        lab = label_episode(ep, det)
        out[name] = (lab, label_errors(ep, lab))
    return out


def _record_and_label(job):
    """Worker: record one seed (in memory) and label it; a failed expert run returns its reason."""
    from ttlib.sim.demo import run_expert_episode
    from ttlib.sim.recorder import _worker_world

    seed, ood, cfg, detector_path = job
    world = _worker_world(cfg["image_hw"], cfg["control_hz"], cfg["physics_hz"])
    ep, failure = run_expert_episode(world, seed, ood=ood)
    if failure is not None:
        return {"seed": seed, "ood": ood, "failure": failure}
    return _label_one(ep, detector_path)


def _collect(seeds, ood: bool, n: int, cfg, detector_path, workers: int, progress: bool, desc: str):
    """Label the first ``n`` seeds whose expert run succeeds."""
    from tqdm.auto import tqdm

    done, failures, it = [], [], iter(seeds)
    bar = tqdm(total=n, desc=desc, disable=not progress)
    pool = mp.get_context("spawn").Pool(workers) if workers > 1 else None
    try:
        while len(done) < n:
            batch = [s for _, s in zip(range(max(1, (n - len(done)) if pool else 1)), it)]
            if not batch:
                break
            jobs = [(s, ood, cfg, detector_path) for s in batch]
            results = pool.map(_record_and_label, jobs) if pool else [_record_and_label(j) for j in jobs]
            for r in results:
                if "failure" in r:
                    failures.append([r["seed"], r["failure"]])
                elif len(done) < n:
                    done.append(r)
                    bar.update(1)
    finally:
        bar.close()
        if pool is not None:
            pool.close()
    if len(done) < n:
        raise ValueError(f"only {len(done)} of the seeds {seeds.start}:{seeds.stop} gave a demonstration; "
                         f"widen --seeds to get {n}")
    last = max([r["seed"] for r in done] + [f[0] for f in failures])
    return done, failures, f"{seeds.start}:{last + 1}"


def _summaries(results: list) -> dict:
    from ttlib.labeling.evaluate import summarize_errors

    out = {}
    for name in ("learned", "classical"):
        labels = [r[name][0] for r in results]
        errs = [r[name][1] for r in results]
        out[name] = summarize_errors(labels, errs)
    return out


def run(episodes: int, seeds: range, ood_seeds: range, workers: int = 1, data=None,
        detector_path=None, progress: bool = True) -> dict:
    """Run the benchmark and return its result dictionary."""
    from ttlib import config
    from ttlib.labeling.detector import shipped_detector_path

    detector_path = detector_path or shipped_detector_path()
    t0 = time.perf_counter()
    sim = config.profile().sim
    cfg = {"image_hw": tuple(sim.image_hw), "control_hz": sim.control_hz, "physics_hz": sim.physics_hz}
    failures = {}
    if data is not None:
        from ttlib.data.episodes import load_folder

        sets = {}
        for key, ood in (("in_distribution", False), ("ood", True)):
            eps = load_folder(data, ood=ood, limit=episodes)
            sets[key] = [_label_one(ep, detector_path) for ep in eps]
        source = {"data": config.repo_relative(str(data))}
    else:
        sets, used = {}, {}
        sets["in_distribution"], failures["in_distribution"], used["seeds"] = _collect(
            seeds, False, episodes, cfg, detector_path, workers, progress, "bench labeling (test)")
        sets["ood"], failures["ood"], used["ood_seeds"] = _collect(
            ood_seeds, True, episodes, cfg, detector_path, workers, progress, "bench labeling (OOD)")
        source = {**used, "expert_failures_skipped": failures}   # the seeds used, failed ones included
    ind, ood = _summaries(sets["in_distribution"]), _summaries(sets["ood"])
    return {"in_distribution": ind["learned"], "ood": ood["learned"],
            "classical_baseline": ind["classical"], "classical_baseline_ood": ood["classical"],
            "alignment_auto_vs_recorded": alignment_entry(),
            "targets": TARGETS, "detector": config.repo_relative(str(detector_path)),
            "image_hw": list(cfg["image_hw"]), "place_point": "the block's centre at the release frame "
            "(the recorded place_px); the tracked resting point is points.landing",
            **source, "wall_seconds": time.perf_counter() - t0, "workers": int(workers)}


def table(res: dict) -> str:
    """The result as a small Markdown table."""
    lines = ["| pipeline | scenes | episodes | yield | pick median / p90 px | place median / p90 px | "
             "landing median / p90 px |", "|---|---|---|---|---|---|---|"]
    fmt = lambda v: "-" if v is None else f"{v:.2f}"
    for name, key, scenes in (("learned detector", "in_distribution", "in distribution"),
                              ("learned detector", "ood", "OOD"),
                              ("template matching", "classical_baseline", "in distribution"),
                              ("template matching", "classical_baseline_ood", "OOD")):
        r = res[key]
        p = r["points"]
        lines.append(f"| {name} | {scenes} | {r['episodes']} | {r['yield']:.2f} | "
                     f"{fmt(p['pick']['median_px'])} / {fmt(p['pick']['p90_px'])} | "
                     f"{fmt(p['place']['median_px'])} / {fmt(p['place']['p90_px'])} | "
                     f"{fmt(p['landing']['median_px'])} / {fmt(p['landing']['p90_px'])} |")
    return "\n".join(lines)


def main(argv=None) -> int:
    from ttlib import config

    n_default = int(config.profile().labeling.bench_episodes)
    ap = argparse.ArgumentParser(prog="python -m ttlib bench labeling", description=__doc__.split("\n")[0])
    ap.add_argument("--episodes", type=int, default=n_default,
                    help=f"N: demonstrations per test set, in distribution and OOD (default {n_default})")
    ap.add_argument("--seeds", default=None,
                    help=f"in-distribution seed range A:B inside the test range (default {TEST_SEEDS_FROM}:+10N)")
    ap.add_argument("--ood-seeds", default=None,
                    help=f"OOD seed range C:D inside the ood_test range (default {OOD_SEEDS_FROM}:+10N)")
    ap.add_argument("--workers", type=int, default=1)
    ap.add_argument("--data", default=None, help="label this recorded episode folder instead of recording")
    ap.add_argument("--detector", default=None, help="a detector checkpoint (default: the shipped one)")
    ap.add_argument("--json", default=None, help="also write the result here")
    ap.add_argument("--no-progress", action="store_true", help="no progress bars (a run kept in a log)")
    args = ap.parse_args(argv)
    if args.episodes < 1 or args.workers < 1:
        ap.error("--episodes and --workers must be at least 1")
    try:
        seeds = (config.parse_seeds(args.seeds, within="test") if args.seeds
                 else range(TEST_SEEDS_FROM, TEST_SEEDS_FROM + 10 * args.episodes))
        ood_seeds = (config.parse_seeds(args.ood_seeds, within="ood_test") if args.ood_seeds
                     else range(OOD_SEEDS_FROM, OOD_SEEDS_FROM + 10 * args.episodes))
    except ValueError as err:
        ap.error(str(err))
    res = run(args.episodes, seeds, ood_seeds, args.workers, data=args.data, detector_path=args.detector,
              progress=not args.no_progress)
    print(table(res))
    for key in ("in_distribution", "ood", "classical_baseline", "classical_baseline_ood"):
        if res[key]["rejected"]:
            print(f"  {key} rejected: {res[key]['rejected']}")
    if args.json:
        write_json(args.json, res)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
