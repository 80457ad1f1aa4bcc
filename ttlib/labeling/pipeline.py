"""Automatic gesture labels for one episode: key frames, gripper detections, the released object's
track, and the filters that reject an episode with a reason rather than emit a wrong point.

``label_episode(episode) -> Label``:

1. **video check**: RGB uint8 frames of the detector's size, one gripper value per frame;
2. **key frames** from the gripper command (:mod:`ttlib.labeling.keyframes`);
3. **pick point**: the gripper detector on the close frame and the next ``frames_per_event - 1``
   frames (the official code also looks at the close frame and the next two). The arm holds still
   while the fingers close, so the median of the detections is the point and their spread says
   whether to trust it. The detector's point is link 11, between the fingertips: at the close
   frame it sits on the block (the recorded ``pick_px`` is the block's centre there);
4. **place point**: the same on the release frame and the ones after it, where the hand still
   holds the block (the recorded ``place_px`` is the block's centre at the release frame, so this
   is the point the labels are measured against);
5. **landing point**: the released object tracked from the release frame until it rests
   (:mod:`ttlib.labeling.tracking`), its colour read at the pick point in the first frame, before
   the arm arrives. The paper's labels use this point (TrackAnything, for objects dropped in mid
   air); the course's recorded point is the release one, 0.6 to 0.9 px above the landing one
   (the block drops 8 mm), so both are given: ``place_px`` and ``landing_px``;
6. **filters** (:class:`LabelFilters`), each with its reason: a failed video check, no grasp
   event, a gripper never in view, low confidence, an unstable detection, a point at the image's
   edge, pick and place implausibly close or far apart, a lost track, an object that moved on
   after its release.
"""
from __future__ import annotations

import copy
from dataclasses import asdict, dataclass, field

import numpy as np

from ttlib.labeling.keyframes import KeyFrameError, key_frames

RULES = ("video", "no_grasp", "not_in_view", "low_confidence", "unstable", "edge", "too_close",
         "too_far", "lost_track", "moved_after_release")


@dataclass
class LabelFilters:
    """The thresholds of the filters (pixels at the video's size), each with the reason for its value.

    ``min_confidence``: a detector's own scale: the learned detector's heatmap peak is a
    probability; the template's score a correlation (see :func:`default_filters`).
    """
    min_confidence: float = 0.6
    max_spread_px: float = 1.5    # the gripper is still while it closes / opens: its detections agree
    edge_px: float = 1.0          # a point this close to the border may be a gripper partly out of view
    min_distance_px: float = 6.0  # half a block: a placement moves the block at least its own size
    max_distance_px: float = 80.0  # 14 to 66 px over 152 recorded demonstrations; the image is 96 wide
    max_moved_px: float = 3.0     # the block drops 8 mm (under 1 px); more means it rolled or fell
    frames_per_event: int = 3     # the key frame and the two after it


@dataclass
class Label:
    """An episode's automatic gesture label: ``ok`` with the points, or not ``ok`` with the reason
    (``rule`` names the filter that rejected it, one of :data:`RULES`)."""
    ok: bool
    reason: str | None = None
    rule: str | None = None
    pick_frame: int | None = None
    place_frame: int | None = None
    pick_px: tuple | None = None
    place_px: tuple | None = None
    landing_px: tuple | None = None
    confidence: dict = field(default_factory=dict)   # {"pick": c, "place": c}
    spread_px: dict = field(default_factory=dict)
    detections: dict = field(default_factory=dict)   # {"pick": [[frame, x, y, c], ...], "place": ...}
    event: str | None = None                         # "pick" or "place": the event a rejection is about
    rest_frame: int | None = None
    moved_px: float | None = None
    seed: int | None = None

    def to_dict(self) -> dict:
        return asdict(self)


def _reject(rule: str, reason: str, **known) -> Label:
    assert rule in RULES, rule
    if "event" not in known:
        known["event"] = {"too_close": None, "too_far": None, "lost_track": "place",
                          "moved_after_release": "place"}.get(rule)
    return Label(ok=False, reason=reason, rule=rule, **known)


def default_filters(detector) -> LabelFilters:
    """The filters for a detector. The learned one's confidence is the heatmap's mass at its peak
    (0.6: on the 60 validation episodes the empty scenes reach 0.41, the key frames stay above 0.69);
    the template's is a normalised correlation, which hardly tells an empty scene (median 0.40, up
    to 0.45) from the gripper (median 0.60, down to 0.43): 0.4 keeps the gripper and leaves the rest
    to the other filters."""
    if getattr(detector, "kind", "") == "classical":
        return LabelFilters(min_confidence=0.4)
    return LabelFilters()


def check_video(episode, image_hw) -> str | None:
    """Why the episode's video cannot be labelled (None when it can)."""
    frames = np.asarray(episode.frames)
    if frames.ndim != 4 or frames.shape[-1] != 3:
        return f"the video must be (L, H, W, 3) RGB frames, got shape {frames.shape}"
    if frames.dtype != np.uint8:
        return f"the video's frames must be uint8 (0..255), got {frames.dtype}"
    if tuple(frames.shape[1:3]) != tuple(image_hw):
        return (f"the video is {frames.shape[1]} x {frames.shape[2]}, the detector was trained at "
                f"{image_hw[0]} x {image_hw[1]}: resize the frames to that size (and the points back), "
                f"or train a detector at this size")
    if len(np.asarray(episode.gripper)) != len(frames):
        return (f"the gripper signal has {len(np.asarray(episode.gripper))} values for {len(frames)} "
                "frames: pass one gripper command per frame")
    return None


def distance_check(pick_px, place_px, filters: LabelFilters | None = None) -> tuple[str, str] | None:
    """(rule, reason) when the two points are implausibly close or far apart, else None."""
    f = filters or LabelFilters()
    dist = float(np.hypot(pick_px[0] - place_px[0], pick_px[1] - place_px[1]))
    if dist < f.min_distance_px:
        return "too_close", (f"the pick and place points are only {dist:.1f} px apart "
                             f"(< {f.min_distance_px:g}): no object was carried, or both detections "
                             "found the same thing")
    if dist > f.max_distance_px:
        return "too_far", (f"the pick and place points are {dist:.1f} px apart "
                           f"(> {f.max_distance_px:g}): farther than the workspace allows")
    return None


def _event(detector, frames, t: int, n: int, closed: np.ndarray, want_closed: bool):
    """The detections at key frame ``t`` and the frames after it with the same gripper command:
    the median point, the lowest confidence, the spread, and the detections as [frame, x, y, c]."""
    idx = [k for k in range(t, min(len(frames), t + n)) if closed[k] == want_closed]
    dets = detector.detect(frames[idx])
    xy = np.array([d.xy for d in dets])
    conf = float(min(d.confidence for d in dets))
    point = np.median(xy, axis=0)
    spread = float(np.max(np.linalg.norm(xy - point, axis=1))) if len(xy) > 1 else 0.0
    return point, conf, spread, [[int(k), d.x, d.y, d.confidence] for k, d in zip(idx, dets)]


def _ever_in_view(detector, frames, min_confidence: float, every: int = 4) -> bool:
    dets = detector.detect(frames[::every])
    return any(d.confidence >= min_confidence for d in dets)


def label_episode(episode, detector=None, filters: LabelFilters | None = None, track_settings=None) -> Label:
    """The automatic gesture label of one episode (see the module docstring): never raises for what
    the episode holds; a rejection comes back as ``Label(ok=False, reason=..., rule=...)``."""
    from ttlib.labeling.detector import default_detector
    from ttlib.labeling.keyframes import gripper_closed
    from ttlib.labeling.tracking import _object_colour, track_object

    detector = detector or default_detector()
    f = filters or default_filters(detector)
    seed = int(getattr(episode, "seed", -1))
    bad = check_video(episode, detector.image_hw)
    if bad:
        return _reject("video", bad, seed=seed)
    try:
        kf = key_frames(episode.gripper)
    except KeyFrameError as err:
        return _reject("no_grasp", str(err), seed=seed)
    frames = np.asarray(episode.frames)
    closed = gripper_closed(episode.gripper)
    known = {"seed": seed, "pick_frame": kf.close, "place_frame": kf.open}
    h, w = detector.image_hw
    points = {}
    for name, t, want in (("pick", kf.close, True), ("place", kf.open, False)):
        point, conf, spread, dets = _event(detector, frames, t, f.frames_per_event, closed, want)
        known.setdefault("confidence", {})[name] = conf
        known.setdefault("spread_px", {})[name] = spread
        known.setdefault("detections", {})[name] = dets
        what = "close" if name == "pick" else "release"
        if conf < f.min_confidence:
            if not _ever_in_view(detector, frames, f.min_confidence):
                return _reject("not_in_view", "the gripper is never in view: the detector's confidence "
                               f"stays below {f.min_confidence:g} in every frame", event=name, **known)
            return _reject("low_confidence", f"low confidence at the {what} frame {t}: the detector's "
                           f"confidence is {conf:.2f} < {f.min_confidence:g}", event=name, **known)
        if spread > f.max_spread_px:
            return _reject("unstable", f"unstable detection at the {what} frame {t}: the gripper holds "
                           f"still there, but its detections are {spread:.1f} px apart "
                           f"(> {f.max_spread_px:g})", event=name, **known)
        x, y = point
        if min(x, y, (w - 1) - x, (h - 1) - y) < f.edge_px:
            return _reject("edge", f"the {name} point ({x:.1f}, {y:.1f}) is within {f.edge_px:g} px of "
                           "the image's edge: the gripper may be partly out of view", event=name, **known)
        points[name] = (float(x), float(y))
    known.update(pick_px=points["pick"], place_px=points["place"])
    far = distance_check(points["pick"], points["place"], f)
    if far is not None:
        return _reject(*far, **known)
    colour = _object_colour(frames[0], points["pick"])
    track = track_object(frames, kf.open, points["place"], colour, track_settings)
    known.update(landing_px=track.end_px, rest_frame=track.rest, moved_px=track.moved_px)
    if track.lost:
        return _reject("lost_track", track.reason, **known)
    if track.moved_px > f.max_moved_px:
        return _reject("moved_after_release", f"the object moved {track.moved_px:.1f} px after its "
                       f"release (> {f.max_moved_px:g}): it rolled or fell, no single place point",
                       **known)
    return Label(ok=True, **known)


def auto_gesture(episode, label: Label | None = None, detector=None) -> dict:
    """A copy of ``episode.gesture`` with the automatic points and frames in place of the recorded
    ones (ValueError, with the reason, for an episode the filters rejected: skip it)."""
    label = label or label_episode(episode, detector)
    if not label.ok:
        raise ValueError(f"episode {label.seed} has no automatic label ({label.rule}): {label.reason}; "
                         "leave it out of the automatically labelled set")
    out = copy.deepcopy(dict(episode.gesture))
    out.update(pick_frame=int(label.pick_frame), place_frame=int(label.place_frame),
               pick_px=[float(v) for v in label.pick_px], place_px=[float(v) for v in label.place_px])
    return out


def auto_labelled(episodes, detector=None) -> tuple[list, list[Label]]:
    """The episodes the filters keep, each a copy whose ``gesture`` holds its automatic labels, and
    every episode's :class:`Label` (for the yield and the reasons of the rejected ones)."""
    kept, labels = [], []
    for ep in episodes:
        lab = label_episode(ep, detector)
        labels.append(lab)
        if lab.ok:
            new = copy.copy(ep)
            new.gesture = auto_gesture(ep, lab)
            kept.append(new)
    return kept, labels
