"""Benchmark of the simulator and the scripted expert: success in and out of distribution, speed.

``python -m ttlib bench sim [--episodes N] [--seeds A:B] [--workers W] [--json FILE]``

One seed range gives both test sets: the first N seeds of A:B are run once as in-distribution
scenes (``ood=False``) and once as OOD scenes (``ood=True``: the same seeds, the same layouts
wherever the OOD task needs no resampling, four identical blocks). Every episode is filmed at every
step, exactly as when recording, but nothing is written. Every seed counts: a failed expert run is
a failure here (the recorder would skip it).

JSON::

    {"in_distribution": {"pick": p, "place": p, "episodes": n},
     "ood": {"pick": p, "place": p, "episodes": n},
     "episodes_per_min": r, "ms_per_frame": m, "mean_episode_steps": s, ...}

``place`` is the paper's overall place success (pick AND place); ``ms_per_frame`` is the mean time
of one rendered frame; ``episodes_per_min`` counts all 2N episodes over the wall time with W workers.
"""
from __future__ import annotations

import argparse
import multiprocessing as mp
import os
import sys
import time

from ttlib.bench import write_json


def _bench_one(job):
    from ttlib.sim.demo import run_expert_episode
    from ttlib.sim.recorder import _worker_world

    seed, ood, cfg = job
    world = _worker_world(cfg["image_hw"], cfg["control_hz"], cfg["physics_hz"])
    r0, f0, t0 = world.render_seconds, world.frames_rendered, time.perf_counter()
    ep, failure = run_expert_episode(world, seed, ood=ood)
    return {"seed": seed, "ood": ood, "pick": bool(ep.success["pick"]),
            "place": bool(ep.success["success"]), "failure": failure, "steps": len(ep),
            "render_seconds": world.render_seconds - r0, "frames": world.frames_rendered - f0,
            "seconds": time.perf_counter() - t0, "relation": ep.task["relation"]}


def run(episodes: int, seeds: range, workers: int = 1, progress: bool = True) -> dict:
    """Run the benchmark and return its result dictionary."""
    from ttlib.bench import cpu_times, steal_fraction
    from tqdm.auto import tqdm

    from ttlib import config

    sim = config.profile().sim
    cfg = {"image_hw": tuple(sim.image_hw), "control_hz": sim.control_hz,
           "physics_hz": sim.physics_hz}
    chosen = list(seeds)[: int(episodes)]
    jobs = [(s, False, cfg) for s in chosen] + [(s, True, cfg) for s in chosen]
    t0, cpu_start = time.perf_counter(), cpu_times()
    results = []
    if workers > 1:
        with mp.get_context("spawn").Pool(int(workers)) as pool:
            for r in tqdm(pool.imap_unordered(_bench_one, jobs), total=len(jobs), desc="bench sim",
                          disable=not progress):
                results.append(r)
    else:
        for j in tqdm(jobs, desc="bench sim", disable=not progress):
            results.append(_bench_one(j))
    wall = time.perf_counter() - t0

    def rates(rs):
        n = len(rs)
        return {"pick": sum(r["pick"] for r in rs) / max(n, 1),
                "place": sum(r["place"] for r in rs) / max(n, 1), "episodes": n,
                "expert_failures": sorted([r["seed"], r["failure"]] for r in rs if r["failure"])}

    ind = [r for r in results if not r["ood"]]
    ood = [r for r in results if r["ood"]]
    frames = sum(r["frames"] for r in results)
    try:
        load = os.getloadavg()[0]
    except OSError:
        load = None
    return {"in_distribution": rates(ind), "ood": rates(ood),
            "episodes_per_min": len(results) / wall * 60.0,
            "ms_per_frame": 1000.0 * sum(r["render_seconds"] for r in results) / max(frames, 1),
            "mean_episode_steps": sum(r["steps"] for r in results) / max(len(results), 1),
            "min_episode_steps": min((r["steps"] for r in results), default=0),
            "max_episode_steps": max((r["steps"] for r in results), default=0),
            "seconds_per_episode_per_worker": sum(r["seconds"] for r in results) / max(len(results), 1),
            "wall_seconds": wall, "workers": int(workers),
            "seeds": f"{chosen[0]}:{chosen[-1] + 1}" if chosen else "", "image_hw": list(cfg["image_hw"]),
            "cpu_count": os.cpu_count(), "load_average_1min_at_end": load,
            "cpu_steal_fraction": steal_fraction(cpu_start)}


def table(res: dict) -> str:
    """The result as a small Markdown table."""
    lines = ["| scenes | episodes | pick | place (pick and place) |", "|---|---|---|---|"]
    for name, key in (("in distribution", "in_distribution"), ("OOD", "ood")):
        r = res[key]
        lines.append(f"| {name} | {r['episodes']} | {r['pick']:.3f} | {r['place']:.3f} |")
    lines.append("")
    lines.append(f"{res['episodes_per_min']:.1f} episodes/min with {res['workers']} workers, "
                 f"{res['ms_per_frame']:.2f} ms per frame at {res['image_hw'][0]}x{res['image_hw'][1]}, "
                 f"{res['mean_episode_steps']:.1f} steps per episode "
                 f"({res['min_episode_steps']} to {res['max_episode_steps']})")
    return "\n".join(lines)


def main(argv=None) -> int:
    from ttlib import config

    sim = config.profile().sim
    lo = config.seed_range("test")[0]
    ap = argparse.ArgumentParser(prog="python -m ttlib bench sim", description=__doc__.split("\n")[0])
    ap.add_argument("--episodes", type=int, default=sim.bench_episodes,
                    help="N: scenes per test set (in distribution and OOD each)")
    ap.add_argument("--seeds", default=None, help=f"seed range A:B (default: {lo}:{lo}+N, the test range)")
    ap.add_argument("--workers", type=int, default=sim.workers)
    ap.add_argument("--json", default=None, help="also write the result here")
    args = ap.parse_args(argv)
    if args.episodes < 1 or args.workers < 1:
        ap.error("--episodes and --workers must be at least 1")
    seeds = config.parse_seeds(args.seeds) if args.seeds else range(lo, lo + args.episodes)
    res = run(args.episodes, seeds, args.workers)
    print(table(res))
    for key in ("in_distribution", "ood"):
        for seed, why in res[key]["expert_failures"]:
            print(f"  {key} seed {seed}: {why}")
    if args.json:
        write_json(args.json, res)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
