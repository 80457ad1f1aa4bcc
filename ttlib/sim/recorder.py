"""Record scripted episodes into an episode folder, in parallel, resumably, deterministically.

``record(episodes=N, seeds=range(A, B), out=DIR, workers=W)`` fills DIR with the episodes of the
first N seeds of A:B whose expert run succeeds, one file ``episode_<seed:07d>.npz`` each, and a
``manifest.json`` (every episode's sha256 content hash, the recording configuration, the seeds that
failed and why). The CLI is ``python -m ttlib data record --episodes N --seeds A:B --out DIR
--workers W [--ood] [--overwrite]``.

* **Deterministic**: an episode depends only on its seed and the configuration (each one rebuilds
  its simulator from scratch), so the same seed gives the same bytes in any worker, in any order.
* **Failures are skipped, not recorded**: a seed whose expert run fails (IK out of reach, a dropped
  block, a missed goal) is listed under ``failed`` in the manifest and reported, and the recorder
  goes on to the next seed of the range. Which seeds end up recorded is therefore fixed too: the
  first N successful ones, whatever the number of workers.
* **Resumable**: rerun after an interruption, it keeps every finished episode whose file matches
  its hash (or, if the manifest missed it, reads back whole), and records only the rest. Files are
  written under a temporary name and renamed when complete, so no partial episode ever exists;
  stale temporary files of a killed run are removed.
* **One configuration per folder**: a folder recorded with another configuration (image size,
  control rate, camera, OOD mode, simulator version) is refused unless ``overwrite=True``, which
  deletes its episodes and manifest first.
* **OOD**: ``ood=None`` (the default, no ``--ood`` flag) makes a scene OOD exactly when its seed lies
  in ``config.seed_range("ood_test")``; ``ood=True`` (``--ood``) makes every scene OOD, and
  ``ood=False`` none. The mode is part of the folder's configuration.
* **Kinds**: ``kind="demo"`` (the default) records the expert's pick-and-place demonstrations;
  ``kind="motion"`` (``--kind motion``) records generic motion for the video model's stage 0
  (``ttlib.sim.motion``: the arm wanders, pushes, drops and places blocks, with no prompt). The kind
  is part of the configuration, so motion episodes never land in a folder of demonstrations (or the
  other way round). Motion seeds come from the training range, e.g. ``--seeds 500000:500400``.
  ``kind="perturbed"`` records demonstrations whose executed actions carry seeded noise while the
  expert's clean actions are recorded (``ttlib.sim.perturb``, DART): extra training data for the
  policies, from states a little off the expert's path. Seeds e.g. ``--seeds 300000:302000``.
  ``kind="perturbed_turn"`` adds the delayed turn (``ttlib.sim.perturb``): the approach's turn to a
  cube's yaw is executed up to 20 steps late, so the expert's turn is recorded at the unturned
  states a policy that never turns ends up in.
  ``kind="second_task"`` records, for each seed, a demonstration of a *second* task on the same
  scene that picks another block (``ttlib.sim.tasks.second_task_spec``): with the training seeds,
  every training first frame then comes with two prompts, so the video model must read the prompt
  to know which block moves (one prompt per first frame lets it memorise the frame instead).
  ``kind="twin_task"`` records, for a seed whose pick has a colour twin (the same colour, the other
  shape), a task that picks the twin (``ttlib.sim.tasks.twin_task_spec``); other seeds are skipped.
  Beside the seed's own demonstration, two prompts that differ in the shape word move two blocks.
"""
from __future__ import annotations

import argparse
import multiprocessing as mp
import sys
import time
from pathlib import Path

from ttlib.data.episodes import (FORMAT, MANIFEST, episode_filename, file_sha256, load_episode,
                                 read_manifest, save_episode, write_manifest)

_WORLD = None   # one simulator per worker process
KINDS = ("demo", "motion", "perturbed", "perturbed_turn", "second_task", "twin_task")


def _worker_world(image_hw, control_hz: int = 10, physics_hz: int = 240):
    """This process's simulator (made once, rebuilt only if the configuration changes)."""
    global _WORLD
    from ttlib.sim.world import World

    key = (tuple(image_hw), int(control_hz), int(physics_hz))
    if _WORLD is None or _WORLD.key != key:
        if _WORLD is not None:
            _WORLD.close()
        _WORLD = World(image_hw=key[0], control_hz=key[1], physics_hz=key[2])
        _WORLD.key = key
    return _WORLD


def _record_one(job):
    """Worker: run one seed and, if it succeeded, write its file. Returns a small report.

    The folder's configuration says which kind of episode to run (a motion folder's has ``kind``).
    """
    seed, ood, cfg, out = job
    world = _worker_world(cfg["image_hw"], cfg["control_hz"], cfg["physics_hz"])
    t0, r0, f0 = time.perf_counter(), world.render_seconds, world.frames_rendered
    if cfg.get("kind", "demo") == "motion":
        from ttlib.sim.motion import run_motion_episode

        ep, failure = run_motion_episode(world, seed, ood=ood, config_ood=ood)
    else:
        from ttlib.sim.demo import run_expert_episode

        noise = None
        if cfg.get("kind") in ("perturbed", "perturbed_turn"):
            from ttlib.sim.perturb import NoiseSettings

            noise = NoiseSettings(**cfg["noise"])
        ep, failure = run_expert_episode(world, seed, ood=ood, config_ood=ood, noise=noise,
                                         second_task=cfg.get("kind") == "second_task",
                                         twin_task=cfg.get("kind") == "twin_task")
        if ep is None:                       # a second task the scene does not have
            return {"seed": seed, "failure": failure, "length": 0,
                    "seconds": time.perf_counter() - t0, "render_seconds": 0.0, "frames": 0,
                    "ood": None, "prompt": None, "task": None, "success": None}
    report = {"seed": seed, "failure": failure, "length": len(ep),
              "seconds": time.perf_counter() - t0, "render_seconds": world.render_seconds - r0,
              "frames": world.frames_rendered - f0, "ood": ep.ood, "prompt": ep.prompt,
              "task": ep.task, "success": ep.success}
    if failure is None:
        path = Path(out) / episode_filename(seed)
        report["sha256"] = save_episode(path, ep)
        report["file"] = path.name
    return report


def check_kind(kind: str) -> str:
    if kind not in KINDS:
        raise ValueError(f"--kind must be one of {KINDS}, got {kind!r}")
    return kind


def default_config(image_hw=None, ood: bool | None = None, kind: str = "demo") -> dict:
    """The recording configuration a folder is checked against.

    A demonstration folder's is unchanged from before kinds existed (so its folders stay valid); a
    motion folder's adds ``kind`` and ``motion_version``, a perturbed one's ``kind`` and ``noise``.
    """
    from ttlib import config
    from ttlib.sim.camera import Camera
    from ttlib.sim.demo import recording_config

    check_kind(kind)
    sim = config.profile().sim
    hw = tuple(int(v) for v in (image_hw if image_hw is not None else sim.image_hw))
    cam = Camera(hw)
    if kind == "motion":
        from ttlib.sim.motion import motion_recording_config

        made = motion_recording_config(cam, sim.control_hz, sim.physics_hz, ood)
    else:
        noise = None
        if kind in ("perturbed", "perturbed_turn"):
            from ttlib.sim.perturb import TURN_DELAY_MAX, NoiseSettings

            noise = NoiseSettings(turn_delay_max=TURN_DELAY_MAX if kind == "perturbed_turn" else 0)
        made = recording_config(cam, sim.control_hz, sim.physics_hz, ood, noise,
                                second_task=kind == "second_task", twin_task=kind == "twin_task")
    return {"format": FORMAT, **made}


def _config_mismatch(theirs: dict | None, cfg: dict) -> str:
    """The refusal for a folder of another configuration, naming the kinds when those differ."""
    kinds = ((theirs or {}).get("kind", "demo"), cfg.get("kind", "demo"))
    why = (f" ({kinds[0]} episodes: {kinds[1]} episodes never share a folder with them)"
           if kinds[0] != kinds[1] else "")
    return (f"holds episodes recorded with another configuration{why}:\n  theirs: {theirs}\n  "
            f"this:   {cfg}\nrecord into another folder, or pass --overwrite (overwrite=True) to "
            f"delete them and start again")


def _valid_existing(out: Path, manifest: dict | None, cfg: dict) -> dict[int, dict]:
    """Episodes already in the folder that are whole: {seed: manifest entry}.

    ValueError for an unlisted file of another configuration (a folder whose manifest is gone):
    it is someone's data, so it is neither kept as ours nor deleted.
    """
    listed = {int(e["seed"]): e for e in (manifest or {}).get("episodes", [])}
    found = {}
    for path in sorted(out.glob("episode_*.npz")):
        try:
            seed = int(path.stem.split("_")[1])
        except (IndexError, ValueError):
            continue
        entry = listed.get(seed)
        sha = file_sha256(path)
        if entry is not None and entry.get("sha256") == sha:
            found[seed] = entry
            continue
        try:  # finished but not yet listed (interrupted between rename and manifest)
            ep = load_episode(path)
        except ValueError:
            path.unlink()
            continue
        theirs = {"format": FORMAT, **ep.config}
        if theirs != cfg:
            raise ValueError(f"{out} (file {path.name}) " + _config_mismatch(theirs, cfg))
        found[seed] = {"seed": seed, "file": path.name, "sha256": sha, "ood": ep.ood,
                       "length": len(ep), "prompt": ep.prompt, "task": ep.task}
    return found


def record(episodes: int, seeds, out, workers: int = 1, overwrite: bool = False,
           ood: bool | None = None, image_hw=None, progress: bool = True, kind: str = "demo") -> dict:
    """Record ``episodes`` successful episodes from ``seeds`` (a range) into folder ``out``.

    ``kind``: ``"demo"`` (expert demonstrations) or ``"motion"`` (generic motion, stage 0).

    Returns a summary: ``recorded`` (seeds written now), ``kept`` (seeds already there), ``failed``
    (``[(seed, reason)]`` met now), ``missing`` (how many the seed range could not supply), and
    ``seconds``. Raises ValueError (before simulating) for a folder of another configuration
    without ``overwrite``, or for bad arguments.
    """
    from tqdm.auto import tqdm

    if int(episodes) < 1:
        raise ValueError(f"--episodes must be at least 1, got {episodes}")
    if int(workers) < 1:
        raise ValueError(f"--workers must be at least 1, got {workers}")
    if isinstance(seeds, str):
        from ttlib import config

        seeds = config.parse_seeds(seeds)
    seeds = range(seeds.start, seeds.stop) if isinstance(seeds, range) else list(seeds)
    cfg = default_config(image_hw, ood, check_kind(kind))
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    for stale in out.glob(".episode_*.tmp-*"):
        stale.unlink()
    manifest = read_manifest(out)
    if manifest is not None and manifest.get("config") != cfg:
        if not overwrite:
            raise ValueError(f"{out} " + _config_mismatch(manifest.get("config"), cfg))
    if overwrite and (manifest is not None or any(out.glob("episode_*.npz"))):
        for path in out.glob("episode_*.npz"):
            path.unlink()
        (out / MANIFEST).unlink(missing_ok=True)
        manifest = None
    done = _valid_existing(out, manifest, cfg)
    failed = {int(f["seed"]): f["reason"] for f in (manifest or {}).get("failed", [])}
    state = {"config": cfg, "episodes": done, "failed": failed}

    def save_manifest():
        write_manifest(out, {"format": "ttlib-episode-folder/1", "config": cfg,
                             "episodes": [state["episodes"][s] for s in sorted(state["episodes"])],
                             "failed": [{"seed": s, "reason": r}
                                        for s, r in sorted(state["failed"].items())]})

    t0 = time.perf_counter()
    recorded, kept, new_failures = [], [], []
    n_ok, i = 0, 0
    bar = tqdm(total=int(episodes), desc=f"record {out.name}", disable=not progress, unit="ep")
    pool = None
    try:
        while n_ok < episodes and i < len(seeds):
            batch = []
            while n_ok + len(batch) < episodes and i < len(seeds):
                s = int(seeds[i])
                i += 1
                if s in done:
                    n_ok += 1
                    kept.append(s)
                    bar.update(1)
                elif s not in failed:
                    batch.append(s)
            if not batch:
                continue
            jobs = [(s, ood, cfg, str(out)) for s in batch]
            if workers > 1 and pool is None:
                pool = mp.get_context("spawn").Pool(int(workers))
            results = pool.imap_unordered(_record_one, jobs) if pool else map(_record_one, jobs)
            for rep in results:
                s = rep["seed"]
                if rep["failure"] is None:
                    n_ok += 1
                    recorded.append(s)
                    state["episodes"][s] = {k: rep[k] for k in
                                            ("seed", "file", "sha256", "ood", "length", "prompt", "task")}
                    bar.update(1)
                else:
                    state["failed"][s] = rep["failure"]
                    new_failures.append((s, rep["failure"]))
                    who = "motion episode" if kind == "motion" else "expert"   # every other kind runs the expert
                    bar.write(f"seed {s}: {who} failed ({rep['failure']}); trying the next seed")
                save_manifest()
        save_manifest()
    finally:
        bar.close()
        if pool is not None:
            pool.terminate()
            pool.join()
    missing = max(0, int(episodes) - n_ok)
    if missing:
        print(f"the seed range ran out: {missing} of {episodes} episodes could not be recorded "
              f"(widen --seeds)", file=sys.stderr)
    return {"out": str(out), "recorded": sorted(recorded), "kept": sorted(kept),
            "failed": new_failures, "missing": missing, "seconds": time.perf_counter() - t0}


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="python -m ttlib data record",
                                 description="Record scripted demonstrations (or generic motion, "
                                             "--kind motion) into an episode folder.")
    ap.add_argument("--episodes", type=int, required=True, help="how many successful episodes")
    ap.add_argument("--seeds", required=True,
                    help="seed range A:B (half-open); failed seeds are skipped, the next ones used")
    ap.add_argument("--out", required=True, help="the episode folder")
    ap.add_argument("--workers", type=int, default=1, help="worker processes (one simulator each)")
    ap.add_argument("--ood", action="store_true",
                    help="make every scene OOD (default: OOD iff the seed is in the ood_test range)")
    ap.add_argument("--overwrite", action="store_true",
                    help="delete a folder of another configuration and record it again")
    ap.add_argument("--image-hw", default=None, help="frame size HxW (default: the profile's)")
    ap.add_argument("--kind", choices=KINDS, default="demo",
                    help="demo: expert pick-and-place demonstrations (default); motion: generic "
                         "motion for the video model's stage 0 (wander, push, drop, place); "
                         "perturbed: demonstrations executed with noise; perturbed_turn: the same "
                         "with the approach's turn executed late; second_task: each seed's "
                         "scene with a second task that picks another block")
    return ap


def main_record(argv=None) -> int:
    """``python -m ttlib data record ...``; returns the exit status (1 if episodes are missing)."""
    from ttlib import config

    args = build_parser().parse_args(argv)
    hw = None
    if args.image_hw:
        try:
            hw = tuple(int(v) for v in args.image_hw.lower().split("x"))
            assert len(hw) == 2 and min(hw) > 0
        except (ValueError, AssertionError):
            raise SystemExit(f"--image-hw must look like 64x96, got {args.image_hw!r}") from None
    try:
        summary = record(args.episodes, config.parse_seeds(args.seeds), args.out, args.workers,
                         overwrite=args.overwrite, ood=True if args.ood else None, image_hw=hw,
                         kind=args.kind)
    except ValueError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    print(f"{args.out}: {len(summary['recorded'])} recorded, {len(summary['kept'])} kept, "
          f"{len(summary['failed'])} failed seeds skipped, {summary['seconds']:.1f} s")
    for s, why in summary["failed"]:
        print(f"  seed {s}: {why}")
    return 1 if summary["missing"] else 0


if __name__ == "__main__":
    sys.exit(main_record(sys.argv[1:]))
