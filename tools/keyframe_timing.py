"""How much of V+L+G's picture-quality gap is the gesture's timing? (notebook 03, section 6)

At inference the two gesture points sit on the branch's fixed key frames
(``settings["gesture_branch"]["frames"]``, 2 and 5 of 8); in training they sat on the clip frames
nearest the expert's own grasp and release (``ttlib.data.gestures.key_frames``). This probe makes
each scene's V+L+G plan twice, the regular prompt and the recorded gesture, seeded by the scene as
``bench vdm`` does: once with the fixed frames, once with the expert's own, and compares PSNR, SSIM
and the judge's verdict against the expert's clip, scene by scene (95 % bootstrap). A user cannot
know the expert's timing, so the second plan is an oracle: it measures a cause, it ships nothing.

    python tools/keyframe_timing.py [--episodes 48] [--seeds A:B] [--vl-json results/vdm_quality48.json]
                                    [--json FILE]

``--vl-json``: a ``bench vdm`` result of the same scenes; its V+L per-scene scores are compared with
the expert-frame plans as well. Test scenes by default (the figures the README cites); one plan
takes about 3.5 s on a core.
"""
from __future__ import annotations

import argparse
import contextlib
import json
from pathlib import Path

import numpy as np


def expert_key_frames(episode, num_frames: int) -> list[int]:
    """The clip frames training puts the two points on (``GestureClipDataset.key_frame_table``'s
    rule) for an episode cut to a ``num_frames`` clip: nearest its grasp and its release."""
    from ttlib.data.gestures import key_frames
    from ttlib.vdm.clips import clip_indices

    g = episode.gesture
    if g.get("pick_frame") is None or g.get("place_frame") is None:
        raise ValueError(f"episode {episode.seed} has no recorded grasp and release (the expert failed?)")
    return list(key_frames(clip_indices(len(episode.frames), num_frames), g["pick_frame"], g["place_frame"]))


@contextlib.contextmanager
def key_frames_of(model, frames):
    """The gesture model's inference key frames set to ``frames`` inside the block, restored after."""
    cfg = model.settings["gesture_branch"]
    before = list(cfg["frames"])
    cfg["frames"] = [int(f) for f in frames]
    try:
        yield model
    finally:
        cfg["frames"] = before


def summary(rows: list[dict], vl: dict | None = None) -> dict:
    """Scene-by-scene differences of the per-scene rows ({"fixed": {...}, "expert": {...}}), and of
    the expert-frame plans against V+L's per-scene scores ``vl`` ({seed: {"psnr":, "ssim":}})."""
    from ttlib.eval.rates import paired_mean_difference

    out = {"scenes": len(rows), "other_frames": sum(r["expert_frames"] != r["fixed_frames"] for r in rows)}
    for k in ("fixed", "expert"):
        out[k] = {m: float(np.mean([r[k][m] for r in rows])) for m in ("psnr", "ssim")}
        out[k]["aligned"] = int(sum(r[k]["aligned"] for r in rows))
    out["expert_minus_fixed"] = {m: paired_mean_difference([r["expert"][m] for r in rows],
                                                           [r["fixed"][m] for r in rows]) for m in ("psnr", "ssim")}
    if vl:
        both = [r for r in rows if r["seed"] in vl]
        out["expert_minus_VL"] = {m: paired_mean_difference([r["expert"][m] for r in both],
                                                            [vl[r["seed"]][m] for r in both]) for m in ("psnr", "ssim")}
    return out


def vl_per_scene(path) -> dict:
    """{seed: {"psnr": dB, "ssim": s}} of V+L from a ``bench vdm`` JSON's ``per_scene``."""
    ps = json.loads(Path(path).read_text())["per_scene"]
    if "VL" not in ps:
        raise ValueError(f"{path} has no V+L row in per_scene: run bench vdm with --rows VL,VLG")
    return {int(s): {"psnr": p, "ssim": q} for s, p, q in zip(ps["seeds"], ps["VL"]["psnr_db"], ps["VL"]["ssim"])}


def run(seeds, progress: bool = True) -> list[dict]:
    from tqdm.auto import tqdm

    from ttlib import config
    from ttlib.bench.vdm import _chw, plan_for, record_scenes, recorded_gesture
    from ttlib.eval.alignment import intent_of, judge, subsample
    from ttlib.eval.video import PSNR_CAP_DB, compare_videos
    from ttlib.vdm.sampling import default_autoencoder, default_model

    episodes, _ = record_scenes(list(seeds), False, progress)
    model, ae = default_model("vdm_VLG"), default_autoencoder()
    T, fixed = model.settings["num_frames"], list(model.settings["gesture_branch"]["frames"])
    steps = config.profile_dict()["vdm"]["sampler"]["steps"]
    rows = []
    for ep in tqdm(episodes, desc="scenes", disable=not progress):
        real = _chw(subsample(ep.frames, T)[None])
        row = {"seed": int(ep.seed), "fixed_frames": fixed, "expert_frames": expert_key_frames(ep, T)}
        for name in ("fixed", "expert"):
            with key_frames_of(model, row[f"{name}_frames"]):
                plan = plan_for(model, ae, ep, ep.prompt, recorded_gesture(ep), steps)
            c = compare_videos(_chw(plan[None]), real)
            row[name] = {"psnr": float(min(c["psnr_db"], PSNR_CAP_DB)), "ssim": float(c["ssim"]),
                         "aligned": bool(judge(plan, intent_of(ep)).aligned)}
        rows.append(row)
    return rows


def report(s: dict) -> str:
    def diff(d):
        return f"{d['difference']:+.4f} [{d['low']:+.4f}, {d['high']:+.4f}] (ahead on {d['scenes_ahead']} of {d['scenes']})"
    lines = [f"{s['scenes']} scenes, {s['other_frames']} with expert key frames other than the fixed ones"]
    for k in ("fixed", "expert"):
        lines.append(f"  {k:6s} frames: PSNR {s[k]['psnr']:.2f} dB, SSIM {s[k]['ssim']:.4f}, aligned {s[k]['aligned']}")
    for key, label in (("expert_minus_fixed", "expert - fixed"), ("expert_minus_VL", "expert-frame V+L+G - V+L")):
        if key in s:
            lines.append(f"  {label}: PSNR {diff(s[key]['psnr'])}; SSIM {diff(s[key]['ssim'])}")
    return "\n".join(lines)


def main(argv=None) -> int:
    from ttlib import config

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--episodes", type=int, default=48)
    ap.add_argument("--seeds", default=None, help="scenes A:B (default: the test range)")
    ap.add_argument("--vl-json", default=None, help="a bench vdm JSON of the same scenes with a V+L row")
    ap.add_argument("--json", default=None)
    args = ap.parse_args(argv)
    seeds = config.parse_seeds(args.seeds) if args.seeds else range(*config.seed_range("test"))
    rows = run(list(seeds)[:args.episodes])
    s = summary(rows, vl_per_scene(args.vl_json) if args.vl_json else None)
    print(report(s))
    if args.json:
        Path(args.json).write_text(json.dumps({"summary": s, "scenes": rows}, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
