"""Benchmark of user alignment (the paper's Table 1, notebook 03): does each model's plan do what
the user asked, with language, with gesture, with both?

``python -m ttlib bench align [--episodes N] [--seeds A:B] [--ood-seeds C:D] [--steps S]
[--rows R,...] [--json FILE]``

Scenes: the first N seeds of the test range (in distribution) and of the OOD test range (four
identical blocks), or, with ``--seeds A:B``, the first N of A:B once as in-distribution and once as
OOD scenes (as ``bench rollouts`` does; ``--ood-seeds`` gives the OOD ones their own range). Each
scene's expert demonstration is recorded here and gives the intent the judge checks and the gesture
a user would give: "this" is the picked block where the gripper closed, "there" where it let go.

Rows (the paper's modalities): ``stage0`` (the base model), ``V`` (vision only), ``VL`` (vision +
language), ``VG`` (vision + gesture, no text) and ``VLG`` (vision + language + gesture). Models
with a prompt make one plan with the regular prompt and one with the deictic one ("put this to
there"); the others make one plan, reported under both keys. ``per_task``: the same split by the
task's kind (near: in front of, behind, left of, right of; stack: on top of).

``counterfactual``: the first frame kept, the deictic prompt, but the gesture points at a
*different* task on the same scene (another block, or a goal two block sizes away:
``ttlib.eval.alignment.other_task``); the plan must follow the gesture, and the judge checks it
against the gestured intent. ``click_noise_3px``: the same counterfactual gestures with each point
moved by up to 3 px in a random direction (a learner's click): V+L+G's alignment must hold.

``--checkpoint ROW=PATH`` measures a row from a checkpoint of one's own (a training run's), as a
ship rule is fixed on validation seeds before the shipped model is measured on the test seeds.

``seconds_per_plan``: the mean time of one V+L and one V+L+G plan in this run, on this machine.

With ``--json`` naming an earlier result of the same scenes and sampler steps, the rows measured
there and not here are kept (their counterfactual and plan times too), so a new row joins the
table without re-planning the others; ``filled_from`` lists the rows kept.
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

from ttlib.bench import earlier_result, same_scenes, write_json
from ttlib.bench.vdm import plan_for, recorded_gesture

ROWS = ("stage0", "V", "VL", "VG", "VLG")
CHECKPOINTS = {"stage0": "vdm_stage0", "V": "vdm_V", "VL": "vdm_VL", "VG": "vdm_VG", "VLG": "vdm_VLG"}
CLICK_NOISE_PX = 3.0


def jitter_point(point, radius: float, rng: np.random.Generator, image_hw) -> tuple[float, float]:
    """A point moved by up to ``radius`` px in a random direction (uniform over the disc), kept in
    the frame."""
    r = radius * np.sqrt(rng.uniform())
    a = rng.uniform(0, 2 * np.pi)
    h, w = image_hw
    return (float(np.clip(point[0] + r * np.cos(a), 0, w - 1)),
            float(np.clip(point[1] + r * np.sin(a), 0, h - 1)))


def counterfactual_tasks(episodes, seed: int = 0):
    """Per episode (task, intent) of another task on its scene, or None where none turns up."""
    from ttlib.eval.alignment import intent_from_task, other_task
    from ttlib.sim.camera import Camera
    from ttlib.sim.scene import Scene

    rng = np.random.default_rng(seed)
    out = []
    for ep in episodes:
        task = other_task(ep, rng)
        if task is None:
            out.append(None)
            continue
        out.append((task, intent_from_task(Scene.from_dict(ep.scene), task, Camera.from_dict(ep.camera))))
    return out


def _rate(flags) -> float | None:
    return float(np.mean(flags)) if len(flags) else None


def load_row(row: str, path):
    """A row's model from a checkpoint of one's own instead of the shipped one (a training run's
    checkpoint, to fix a ship rule on validation seeds): a gesture row's branch goes beside the
    shipped UNet it names."""
    from ttlib.vdm.controlnet import load_gesture_model
    from ttlib.vdm.sampling import GESTURE_MODELS, default_model
    from ttlib.vdm.training import load_video_model

    name = CHECKPOINTS[row]
    if name in GESTURE_MODELS:
        return load_gesture_model(path, base=default_model(GESTURE_MODELS[name]))
    return load_video_model(path)


def run(episodes: int, seeds=None, ood_seeds=None, steps: int | None = None, rows=ROWS,
        progress: bool = True, checkpoints: dict | None = None) -> dict:
    from tqdm.auto import tqdm

    from ttlib import config
    from ttlib.bench.rollouts import choose_seeds
    from ttlib.bench.vdm import record_scenes
    from ttlib.eval.alignment import intent_of, judge, validate_judge
    from ttlib.sim.tasks import Task, deictic_prompt
    from ttlib.vdm.sampling import checkpoint_path, default_autoencoder, default_model

    v = config.profile_dict()["vdm"]
    steps = steps or v["sampler"]["steps"]
    unknown = [r for r in rows if r not in ROWS]
    if unknown:
        raise ValueError(f"unknown rows {unknown}: choose from {list(ROWS)}")
    checkpoints = dict(checkpoints or {})
    unknown = [r for r in checkpoints if r not in rows]
    if unknown:
        raise ValueError(f"--checkpoint names rows {unknown} that are not among --rows {list(rows)}")
    # fail early, naming the stage
    paths = {r: checkpoints[r] if r in checkpoints else checkpoint_path(CHECKPOINTS[r]) for r in rows}
    ae = default_autoencoder()
    models = {r: load_row(r, paths[r]) if r in checkpoints else default_model(CHECKPOINTS[r]) for r in rows}
    all_seeds, flags = choose_seeds(episodes, seeds, ood_seeds)
    ind, failed_ind = record_scenes([s for s, f in zip(all_seeds, flags) if not f], False, progress)
    ood, failed_ood = record_scenes([s for s, f in zip(all_seeds, flags) if f], True, progress)
    T = v["frames"]
    result = {"judge": {k: val for k, val in validate_judge(ind + ood, frames_per_video=T).items()
                        if k in ("gt_aligned", "mismatched_aligned")}}
    times = {"VL": [], "VLG": []}
    table, verdicts = {}, {}
    bar = tqdm(total=sum((2 if models[r].mode == "VL" else 1) * (len(ind) + len(ood)) for r in rows),
               desc="plans", disable=not progress, leave=False)
    for r in rows:
        model = models[r]
        kinds = ("prompt", "deictic_prompt") if model.mode == "VL" else (None,)
        table[r], verdicts[r] = {}, {}
        for name, eps in (("in_distribution", ind), ("ood", ood)):
            got = {}
            for kind in kinds:
                flags_k = []
                for ep in eps:
                    t0 = time.perf_counter()
                    video = plan_for(model, ae, ep, getattr(ep, kind) if kind else None, recorded_gesture(ep), steps)
                    if r in times and kind == "prompt" and name == "in_distribution":
                        times[r].append(time.perf_counter() - t0)
                    flags_k.append(bool(judge(video, intent_of(ep)).aligned))
                    bar.update()
                got[kind or "none"] = np.array(flags_k, dtype=bool)
            reg, dei = got.get("prompt", got.get("none")), got.get("deictic_prompt", got.get("none"))
            cell = {"regular": _rate(reg), "deictic": _rate(dei)}
            if name == "in_distribution":
                kinds_of = np.array([Task.from_dict(ep.task).kind for ep in eps])
                cell["per_task"] = {k: {"regular": _rate(reg[kinds_of == k]), "deictic": _rate(dei[kinds_of == k]),
                                        "scenes": int((kinds_of == k).sum())} for k in ("near", "stack")}
            table[r][name] = cell
            verdicts[r][name] = {"seeds": [int(ep.seed) for ep in eps], "regular": reg.tolist(),
                                 "deictic": dei.tolist()}
    bar.close()
    result["rows"] = table

    counter = counterfactual_tasks(ind)
    result["counterfactual"], result["click_noise_3px"] = {}, {}
    rng = np.random.default_rng(1)
    for r in (x for x in ("VG", "VLG") if x in rows):
        clean, noisy = [], []
        for ep, ct in tqdm(list(zip(ind, counter)), desc=f"counterfactual {r}", disable=not progress, leave=False):
            if ct is None:
                continue
            task, intent = ct
            g = (intent.pick_px, intent.goal_px)
            clean.append(bool(judge(plan_for(models[r], ae, ep, deictic_prompt(task), g, steps), intent).aligned))
            if r == "VLG":
                hw = intent.image_hw
                gn = (jitter_point(g[0], CLICK_NOISE_PX, rng, hw), jitter_point(g[1], CLICK_NOISE_PX, rng, hw))
                noisy.append(bool(judge(plan_for(models[r], ae, ep, deictic_prompt(task), gn, steps), intent).aligned))
        result["counterfactual"][r] = _rate(clean)
        if r == "VLG":
            result["click_noise_3px"][r] = _rate(noisy)
    result["counterfactual_scenes"] = sum(ct is not None for ct in counter)
    result["seconds_per_plan"] = {k: (float(np.mean(t)) if t else None) for k, t in times.items()}
    result.update({"episodes": len(ind), "ood_episodes": len(ood), "sampler_steps": steps,
                   "in_distribution_seeds": [int(e.seed) for e in ind], "ood_seeds": [int(e.seed) for e in ood],
                   "expert_failures": failed_ind + failed_ood, "profile": config.profile_name(),
                   "checkpoints": {k: str(config.repo_relative(p)) for k, p in paths.items()},
                   "verdicts": verdicts})
    return result


def merge(old: dict | None, new: dict) -> dict:
    """``new`` with the rows of ``old`` it did not measure, when both planned the same scenes."""
    if not same_scenes(old, new):
        return new
    kept = [r for r in old["rows"] if r not in new["rows"]]
    out = dict(new)
    for key in ("rows", "verdicts", "checkpoints"):
        out[key] = {**{r: old.get(key, {})[r] for r in kept if r in old.get(key, {})}, **new[key]}
    out["rows"] = {r: out["rows"][r] for r in ROWS if r in out["rows"]}   # the table's order
    for key in ("counterfactual", "click_noise_3px", "seconds_per_plan"):
        out[key] = {**{r: v for r, v in old.get(key, {}).items() if r in kept}, **{r: v for r, v in new[key].items()
                                                                                    if v is not None}}
    out["filled_from"] = kept
    return out


def _fmt(x) -> str:
    return "  -  " if x is None else f"{x:5.2f}"


def report(res: dict) -> str:
    """The paper's Table 1 as text: one line per row, regular | deictic, per task and averaged."""
    lines = [f"bench align: {res['episodes']} in-distribution + {res['ood_episodes']} OOD scenes, "
             f"{res['sampler_steps']} sampler steps",
             f"judge: ground truth aligned {res['judge']['gt_aligned']:.2f}, mismatched "
             f"{res['judge']['mismatched_aligned']:.2f}",
             "row     near reg/deic   stack reg/deic   in-dist reg/deic   OOD reg/deic"]
    for r, cell in res["rows"].items():
        i, o = cell["in_distribution"], cell["ood"]
        n, s = i["per_task"]["near"], i["per_task"]["stack"]
        lines.append(f"{r:6s}  {_fmt(n['regular'])} {_fmt(n['deictic'])}    {_fmt(s['regular'])} "
                     f"{_fmt(s['deictic'])}     {_fmt(i['regular'])} {_fmt(i['deictic'])}       "
                     f"{_fmt(o['regular'])} {_fmt(o['deictic'])}")
    for r, x in res["counterfactual"].items():
        lines.append(f"counterfactual gestures followed ({r}): {_fmt(x)} of {res['counterfactual_scenes']}")
    for r, x in res["click_noise_3px"].items():
        lines.append(f"  with 3 px click noise ({r}): {_fmt(x)}")
    sp = res["seconds_per_plan"]
    lines.append("seconds per plan: " + ", ".join(f"{k} {v:.2f}" for k, v in sp.items() if v is not None))
    return "\n".join(lines)


def main(argv=None) -> int:
    from ttlib import config
    from ttlib.bench.vdm import _range

    ap = argparse.ArgumentParser(prog="python -m ttlib bench align", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--episodes", type=int, default=config.profile_dict()["vdm"].get("bench_episodes", 10),
                    help="scenes per test set (default: the profile's)")
    ap.add_argument("--seeds", help="scenes A:B (in distribution, and OOD from the same seeds)")
    ap.add_argument("--ood-seeds", help="OOD scenes C:D from their own range")
    ap.add_argument("--steps", type=int, help="Heun steps per plan (default: the profile's)")
    ap.add_argument("--rows", default=",".join(ROWS), help=f"which models (default: {','.join(ROWS)})")
    ap.add_argument("--checkpoint", action="append", default=[], metavar="ROW=PATH",
                    help="measure ROW from this checkpoint instead of the shipped one (a training run's, "
                         "on validation seeds); repeatable")
    ap.add_argument("--json", help="write the result to this file")
    ap.add_argument("--no-progress", action="store_true")
    args = ap.parse_args(argv)
    if args.episodes < 1:
        ap.error("--episodes must be >= 1")
    checkpoints = {}
    for item in args.checkpoint:
        row, sep, path = item.partition("=")
        if not sep or row not in ROWS:
            ap.error(f"--checkpoint takes ROW=PATH with ROW one of {', '.join(ROWS)}, got {item!r}")
        if not Path(path).exists():
            ap.error(f"--checkpoint {row}: {path} does not exist")
        checkpoints[row] = Path(path)
    try:
        res = run(args.episodes, _range(args.seeds), _range(args.ood_seeds), args.steps,
                  rows=tuple(r.strip() for r in args.rows.split(",") if r.strip()),
                  progress=not args.no_progress, checkpoints=checkpoints)
    except (FileNotFoundError, ValueError) as err:
        print(f"bench align: {err}", file=sys.stderr)
        return 2
    if args.json:
        res = merge(earlier_result(args.json), res)
        write_json(args.json, res)
    print(report(res))
    return 0


if __name__ == "__main__":
    sys.exit(main())
