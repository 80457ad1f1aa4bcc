"""How good the automatic labels are, measured against the points the simulator recorded.

For each kept episode: the pixel distance from the automatic pick point to the recorded ``pick_px``
and from the automatic place point to the recorded ``place_px`` (both defined in
:mod:`ttlib.data.episodes`), and from the tracked landing point to the block's centre projected in
the last frame (where it came to rest). The **yield** is the share of episodes the filters keep.
"""
from __future__ import annotations

import math
from collections import Counter

import numpy as np


def landing_truth(episode) -> tuple[float, float]:
    """The picked block's centre projected into the last frame (where it rests)."""
    from ttlib.sim.camera import Camera

    cam = Camera.from_dict(episode.camera)
    return cam.project(np.asarray(episode.block_poses)[-1, int(episode.task["pick"]), :3])


def label_errors(episode, label) -> dict | None:
    """Pixel errors of one kept label (None for a rejected one)."""
    if not label.ok:
        return None
    g = episode.gesture
    out = {"pick": float(np.hypot(*np.subtract(label.pick_px, g["pick_px"]))),
           "place": float(np.hypot(*np.subtract(label.place_px, g["place_px"]))),
           "landing": float(np.hypot(*np.subtract(label.landing_px, landing_truth(episode)))),
           "pick_frame": int(label.pick_frame) - int(g["pick_frame"]),
           "place_frame": int(label.place_frame) - int(g["place_frame"])}
    return out


def _stats(values) -> dict:
    v = np.asarray(values, dtype=float)
    if len(v) == 0:
        return {"median_px": None, "p90_px": None, "max_px": None}
    return {"median_px": float(np.median(v)), "p90_px": float(np.percentile(v, 90)), "max_px": float(v.max())}


def summarize(episodes, labels) -> dict:
    """The benchmark's numbers for one set of episodes and their labels.

    ``median_px`` / ``p90_px``: the worse of the two gesture points (pick, place), so that "both
    points within target" reads off one number; ``points`` has each point on its own, and the
    landing point against the block's resting centre.
    """
    return summarize_errors(labels, [label_errors(ep, lab) for ep, lab in zip(episodes, labels)])


def summarize_errors(labels, errs) -> dict:
    """:func:`summarize` from the labels and their :func:`label_errors` (None for rejected ones)."""
    kept = [e for e in errs if e is not None]
    points = {k: _stats([e[k] for e in kept]) for k in ("pick", "place", "landing")}
    n = len(labels)
    worst = lambda key: (None if not kept else max(points["pick"][key], points["place"][key]))
    return {
        "median_px": worst("median_px"), "p90_px": worst("p90_px"),
        "yield": (len(kept) / n) if n else math.nan, "episodes": n, "kept": len(kept),
        "points": points,
        "key_frames_exact": (sum(e["pick_frame"] == 0 and e["place_frame"] == 0 for e in kept) / len(kept)
                             if kept else None),
        "rejected": dict(sorted(Counter(lab.rule for lab in labels if not lab.ok).items())),
        "rejections": [[lab.seed, lab.rule, lab.reason] for lab in labels if not lab.ok],
    }


def error_table(episodes, labels) -> list[dict]:
    """One row per episode: seed, ok, rule, the errors (kept ones), the confidences."""
    rows = []
    for ep, lab in zip(episodes, labels):
        e = label_errors(ep, lab) or {}
        rows.append({"seed": int(ep.seed), "ood": bool(ep.ood), "ok": lab.ok, "rule": lab.rule,
                     "pick_err_px": e.get("pick"), "place_err_px": e.get("place"),
                     "landing_err_px": e.get("landing"),
                     "pick_conf": lab.confidence.get("pick"), "place_conf": lab.confidence.get("place"),
                     "reason": lab.reason})
    return rows
