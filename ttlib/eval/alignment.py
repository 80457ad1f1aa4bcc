"""The alignment judge: does a video do what was asked? (the course's stand-in for the user study).

The paper asks people whether a generated video plan follows the intended task. The course cannot
ask people for every video, so it asks a small, explainable judge instead. It looks only at the
video's **first frame** (the real observation, where every block stands at its start) and its
**last frame** (the result; the arm has gone home, so nothing hides the blocks), and it knows the
intent in pixels (:class:`Intent`): where each block starts, which one is to be picked, and the
pixel where the picked block's centre should end up (for stacking: the centre of a block resting
on the reference block, i.e. the reference's start lifted by one block size, then projected; it
lands a few pixels *above* the reference in the image).

How it sees the blocks (soft colour masks, so blurry generated frames work too):

* Every pixel is compared with a small palette: the scene's block colours and the table's colour
  (read off the first frame). A block colour is a *line* of shades ``k * rgb`` (k from
  ``SHADE_RANGE``), because the renderer only darkens a face that is turned from the light.
* A pixel belongs to a colour softly: a Gaussian of its distance to that colour, normalised over
  the whole palette (plus a "none of these" entry). So a tan pixel goes to the table even when it
  is somewhat near grey, and a pixel half block, half table counts half.
* A block's **mass** at a place is the sum of its colour's mask over a disk of ``WINDOW_PX``
  around it; its **centroid** is the mask-weighted mean pixel there (a blob centre).

The rules (all distances in pixels at 96 px image width, scaled with the width):

1. *The picked block left its start*: in the last frame at most ``LEFT_FRACTION`` of its
   first-frame mass is still at its start.
2. *It arrived at the goal*: the mass of its colour that is *new* in the last frame (last minus
   first, clipped at 0) forms a blob; its centroid lies within ``GOAL_PX`` of where the block's
   centroid should be (``GOAL_STACK_PX`` for stacking), and the blob holds at least
   ``ARRIVE_FRACTION`` of the block's mass.
3. *The other blocks stayed*: each keeps at least ``KEEP_FRACTION`` of its mass at its start, and
   its centroid (followed by a few mean-shift steps) moved at most ``STAY_PX``. The reference of a
   stacking task is partly hidden by the block on top, so for it only its sideways (x) motion
   counts and ``KEEP_STACK_REF_FRACTION`` of its mass is enough.

Every rule reasons by *position*, so the same code judges out-of-distribution scenes, where all
four blocks have one colour: the mask then holds all four, and what matters is which start
places emptied and where new mass appeared. The middle frames are not looked at: a video in which
the block jumps to the goal without being carried passes (the judge checks the outcome, not the
motion).

:func:`validate_judge` measures the judge itself on recorded episodes: ground-truth videos must be
judged aligned with their own intent, and rejected against another episode's intent and against a
different task on the same scene.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ttlib.sim.camera import Camera
from ttlib.sim.scene import BLOCK_SIZE, COLOURS, Scene
from ttlib.sim.tasks import Task, goal_position, sample_task

REFERENCE_WIDTH = 96          # the pixel tolerances below are for this image width

# Colour model
SHADE_RANGE = (0.4, 1.15)     # a block's pixels are k * its rgb, k in this range (lit to shaded)
COLOUR_SIGMA = 14.0           # soft membership: Gaussian of the rgb distance (0..255 units)
NONE_DISTANCE = 45.0          # a pixel this far from every palette colour belongs to none

# Geometry and rules, in pixels at REFERENCE_WIDTH
WINDOW_PX = 6.0               # radius of the disk where a block's mass is counted (block: ~9 px)
STAY_PX = 2.5                 # another block's centroid may move this much
GOAL_PX = 6.0                 # near tasks: the picked block's centroid within this of its goal
GOAL_STACK_PX = 4.0           # stacking: tighter, the block must sit on the reference
LEFT_FRACTION = 0.35          # picked block: at most this share of its mass still at its start
ARRIVE_FRACTION = 0.5         # the new blob at the goal holds at least this share of its mass
ARRIVE_TWIN_FRACTION = 0.2    # ...stacked on a block of its own colour: only the top part is new
TWIN_MAX_FRACTION = 0.8       # ...and less than a whole block (a whole one stands beside it)
KEEP_FRACTION = 0.6           # other blocks keep at least this share at their start
COVERED_FRACTION = 0.7        # stacking: at most this share of the reference still shows
MIN_BLOCK_MASS = 15.0         # a block at its start in the first frame covers at least this
MEAN_SHIFT_STEPS = 5          # steps that follow a blob's centroid


# -- the intent -------------------------------------------------------------------------------
@dataclass(frozen=True)
class Intent:
    """What the video should show, in pixels of its frames (x right, y down).

    ``pick_px``: the picked block's start; ``goal_px``: the goal of its centre, projected;
    ``others_px``: the start of each other block (indices ``others``); ``colours``: rgb 0..255 of
    every block (index order of the scene); ``place_ref``: the reference block.
    """

    pick: int
    place_ref: int
    pick_px: tuple[float, float]
    goal_px: tuple[float, float]
    others: tuple[int, ...]
    others_px: tuple[tuple[float, float], ...]
    kind: str
    colours: tuple[tuple[float, float, float], ...]
    shapes: tuple[str, ...]
    ood: bool
    image_hw: tuple[int, int]

    def start_px(self, i: int) -> tuple[float, float]:
        """The start pixel of block ``i`` (the picked one or another)."""
        if i == self.pick:
            return self.pick_px
        return self.others_px[self.others.index(i)]


def _rgb255(colour_name: str) -> tuple[float, float, float]:
    return tuple(float(v) * 255.0 for v in COLOURS[colour_name][:3])


def _intent(starts_3d, goal_3d, task: Task, colours, shapes, ood: bool, camera: Camera) -> Intent:
    starts = np.asarray(camera.project(np.asarray(starts_3d, dtype=float)))
    goal = camera.project(np.asarray(goal_3d, dtype=float))
    others = tuple(i for i in range(len(starts)) if i != task.pick)
    px = [(float(x), float(y)) for x, y in starts]
    return Intent(pick=int(task.pick), place_ref=int(task.place_ref), pick_px=px[task.pick],
                  goal_px=(float(goal[0]), float(goal[1])), others=others,
                  others_px=tuple(px[i] for i in others), kind=task.kind,
                  colours=tuple(_rgb255(c) for c in colours), shapes=tuple(shapes),
                  ood=bool(ood), image_hw=(camera.height, camera.width))


def intent_from_task(scene: Scene, task: Task, camera: Camera | None = None) -> Intent:
    """The intent of ``task`` in ``scene`` (start positions from the scene), so that any task on a
    scene can be judged, not only the one that was recorded."""
    camera = camera or Camera()
    return _intent(scene.positions(), goal_position(scene, task, camera), task,
                   [b.colour for b in scene.blocks], [b.shape for b in scene.blocks],
                   scene.ood, camera)


def intent_of(episode) -> Intent:
    """The intent of a recorded episode: starts from its first block poses, its stored goal."""
    camera = Camera.from_dict(episode.camera)
    task = Task.from_dict(episode.task)
    blocks = episode.scene["blocks"]
    goal = episode.goal if len(episode.goal) == 3 else goal_position(
        Scene.from_dict(episode.scene), task, camera)
    return _intent(np.asarray(episode.block_poses)[0, :, :3], goal, task,
                   [b["colour"] for b in blocks], [b["shape"] for b in blocks],
                   bool(episode.ood), camera)


# -- frames -----------------------------------------------------------------------------------
def check_video(frames, image_hw: tuple[int, int] | None = None) -> np.ndarray:
    """The frames as a (T, H, W, 3) uint8 array, or ValueError that says what is wrong."""
    a = np.asarray(frames)
    if a.ndim != 4 or a.shape[-1] != 3:
        hint = ""
        if a.ndim == 4 and a.shape[1] == 3:
            hint = " They look channel-first (T, 3, H, W): move the 3 to the end."
        elif a.ndim == 3 and a.shape[-1] == 3:
            hint = " That is one frame (H, W, 3); a video needs a time axis: (T, H, W, 3)."
        raise ValueError(f"a video must be (T, H, W, 3) uint8 frames, got shape {a.shape}.{hint}")
    if a.dtype != np.uint8:
        hint = (" Floats in [0, 1]? Use (frames * 255).round().astype(np.uint8)."
                if np.issubdtype(a.dtype, np.floating) else "")
        raise ValueError(f"video frames must be uint8 in [0, 255], got dtype {a.dtype}.{hint}")
    if a.shape[0] < 2:
        raise ValueError(f"a video needs at least 2 frames (the first is the observation, the "
                         f"last the result), got {a.shape[0]}")
    if image_hw is not None and tuple(a.shape[1:3]) != tuple(image_hw):
        raise ValueError(f"the frames are {a.shape[1]} x {a.shape[2]} but the intent was made for "
                         f"{image_hw[0]} x {image_hw[1]} images (its pixels would not match)")
    return a


def subsample(frames, n: int) -> np.ndarray:
    """``n`` frames at uniform indices from the first to the last (both included).

    A video plan is short (8 frames); the first must stay the observation and the last the
    result, so the ends are always kept. Fewer frames than ``n``: some repeat.
    """
    frames = np.asarray(frames)
    if n < 2:
        raise ValueError(f"subsample needs n >= 2 (first and last frame), got {n}")
    if len(frames) < 1:
        raise ValueError("subsample got no frames")
    idx = np.linspace(0, len(frames) - 1, n).round().astype(int)
    return frames[idx]


# -- colour masks -----------------------------------------------------------------------------
def shade_distance(image: np.ndarray, rgb) -> np.ndarray:
    """Per pixel, the rgb distance to the nearest shade ``k * rgb`` with k in SHADE_RANGE (H, W)."""
    c = np.asarray(rgb, dtype=float)
    p = image.astype(float)
    k = np.clip((p @ c) / max(float(c @ c), 1e-9), *SHADE_RANGE)
    return np.linalg.norm(p - k[..., None] * c, axis=-1)


def table_colour(frame: np.ndarray) -> np.ndarray:
    """The table's rgb: the median pixel of the first frame (the table fills most of it)."""
    return np.median(frame.reshape(-1, 3).astype(float), axis=0)


def colour_masks(image: np.ndarray, palette: list, table_rgb) -> list[np.ndarray]:
    """Soft membership (H, W) in [0, 1] of each palette colour, normalised over the palette, the
    table and "none of these" (so a pixel nearer the table than a block colour counts little)."""
    d = [shade_distance(image, c) for c in palette]
    d.append(np.linalg.norm(image.astype(float) - np.asarray(table_rgb, dtype=float), axis=-1))
    w = np.exp(-0.5 * (np.stack(d) / COLOUR_SIGMA) ** 2)
    total = w.sum(0) + np.exp(-0.5 * (NONE_DISTANCE / COLOUR_SIGMA) ** 2)
    return list(w[:-1] / total)


# -- blobs ------------------------------------------------------------------------------------
def disk_mass(mask: np.ndarray, centre, radius: float) -> tuple[float, tuple[float, float]]:
    """The mask's sum over a disk and its weighted centroid (the centre itself if it is empty)."""
    h, w = mask.shape
    cx, cy = float(centre[0]), float(centre[1])
    x0, x1 = max(int(np.floor(cx - radius)), 0), min(int(np.ceil(cx + radius)) + 1, w)
    y0, y1 = max(int(np.floor(cy - radius)), 0), min(int(np.ceil(cy + radius)) + 1, h)
    if x0 >= x1 or y0 >= y1:
        return 0.0, (cx, cy)
    ys, xs = np.mgrid[y0:y1, x0:x1]
    m = mask[y0:y1, x0:x1] * ((xs - cx) ** 2 + (ys - cy) ** 2 <= radius ** 2)
    total = float(m.sum())
    if total <= 1e-9:
        return 0.0, (cx, cy)
    return total, (float((m * xs).sum() / total), float((m * ys).sum() / total))


def follow_blob(mask: np.ndarray, start, radius: float, steps: int = MEAN_SHIFT_STEPS):
    """Mean shift: move a disk to its centroid a few times, so it settles on the blob's centre."""
    centre = (float(start[0]), float(start[1]))
    mass = 0.0
    for _ in range(steps):
        mass, new = disk_mass(mask, centre, radius)
        if mass <= 1e-9:
            break
        done = np.hypot(new[0] - centre[0], new[1] - centre[1]) < 0.05
        centre = new
        if done:
            break
    return mass, centre


def densest_point(mask: np.ndarray, radius: float) -> tuple[float, float]:
    """The pixel whose (2r + 1)-square window holds the most mass (an integral image)."""
    r = max(int(round(radius)), 1)
    h, w = mask.shape
    s = np.zeros((h + 1, w + 1))
    s[1:, 1:] = mask.cumsum(0).cumsum(1)
    ys, xs = np.arange(h), np.arange(w)
    y0, y1 = np.clip(ys - r, 0, h), np.clip(ys + r + 1, 0, h)
    x0, x1 = np.clip(xs - r, 0, w), np.clip(xs + r + 1, 0, w)
    box = s[y1][:, x1] - s[y0][:, x1] - s[y1][:, x0] + s[y0][:, x0]
    y, x = np.unravel_index(int(np.argmax(box)), box.shape)
    return float(x), float(y)


# -- the judge --------------------------------------------------------------------------------
@dataclass
class Judgement:
    """The verdict and what it rests on (pixels of the video's frames).

    ``pick_left``: share of the picked block's mass still at its start in the last frame;
    ``pick_end_px``: the centroid of the new blob of its colour (None: no blob appeared);
    ``pick_moved_px``: start centroid to end centroid; ``goal_distance_px``: end centroid to where
    the block's centroid should be (inf: no blob); ``arrived``: the new blob's mass as a share of
    the block's; ``others_kept`` / ``others_moved_px``: per other block index, the share of it
    still at its start and how far its centroid moved; ``failures``: one sentence per broken rule.
    """

    aligned: bool
    reason: str
    pick_left: float
    pick_end_px: tuple[float, float] | None
    pick_moved_px: float
    goal_distance_px: float
    arrived: float
    others_kept: dict = field(default_factory=dict)
    others_moved_px: dict = field(default_factory=dict)
    failures: tuple = ()


@dataclass
class _Views:
    """The two frames' colour masks, the colour of each block, and the pixel scale."""

    masks0: list
    masks1: list
    of_block: list
    scale: float

    @property
    def window(self) -> float:
        return WINDOW_PX * self.scale

    @property
    def min_mass(self) -> float:
        return MIN_BLOCK_MASS * self.scale ** 2

    def pair(self, i: int):
        """Block i's colour mask in the first and in the last frame."""
        c = self.of_block[i]
        return self.masks0[c], self.masks1[c]


def _colour_groups(intent: Intent):
    """Distinct colours of the scene and, per block, the index of its colour in that palette
    (blocks that share a colour, all four in an OOD scene, share a mask)."""
    palette, of_block = [], []
    for rgb in intent.colours:
        if rgb not in palette:
            palette.append(rgb)
        of_block.append(palette.index(rgb))
    return palette, of_block


def _views(video: np.ndarray, intent: Intent, scale: float) -> _Views:
    palette, of_block = _colour_groups(intent)
    table = table_colour(video[0])
    return _Views(colour_masks(video[0], palette, table), colour_masks(video[-1], palette, table),
                  of_block, scale)


def _stacks_on_twin(intent: Intent, views: _Views) -> bool:
    """A stacking task whose two blocks share a colour (always so in an OOD scene)."""
    return intent.kind == "stack" and views.of_block[intent.place_ref] == views.of_block[intent.pick]


def _rule_left(intent: Intent, views: _Views):
    """Rule 1: the picked block's start is (mostly) empty in the last frame."""
    m0, m1 = views.pair(intent.pick)
    mass, centroid = disk_mass(m0, intent.pick_px, views.window)
    failures = []
    if mass < views.min_mass:
        x, y = intent.pick_px
        failures.append(f"the first frame shows no block of the picked colour at its start "
                        f"(x={x:.0f}, y={y:.0f}): an intent for another scene?")
        mass = views.min_mass  # go on measuring against a nominal block
    left = disk_mass(m1, intent.pick_px, views.window)[0] / mass
    if left > LEFT_FRACTION:
        failures.append(f"picked block still at its start ({left:.0%} of it)")
    return mass, centroid, left, failures


def _expected_end(intent: Intent, start_centroid, twin: bool) -> tuple[float, float]:
    """Where the new blob's centroid should be: the goal pixel plus the block's own offset from
    its projected centre to its blob centroid (as measured at its start); on a twin, one more lift
    higher, because only the part rising above the reference is new."""
    ox, oy = start_centroid[0] - intent.pick_px[0], start_centroid[1] - intent.pick_px[1]
    x, y = intent.goal_px[0] + ox, intent.goal_px[1] + oy
    if twin:
        rx, ry = intent.start_px(intent.place_ref)
        x, y = x + intent.goal_px[0] - rx, y + intent.goal_px[1] - ry
    return x, y


def _rule_arrived(intent: Intent, views: _Views, start_mass: float, start_centroid, twin: bool):
    """Rule 2: the densest blob of new picked-colour mass sits at the goal and is big enough."""
    m0, m1 = views.pair(intent.pick)
    new = np.clip(m1 - m0, 0.0, None)
    mass, end = follow_blob(new, densest_point(new, views.window), views.window)
    arrived = mass / start_mass
    need = ARRIVE_TWIN_FRACTION if twin else ARRIVE_FRACTION
    if arrived < need:
        return None, float("inf"), float("nan"), arrived, [
            f"no new blob of the picked colour appeared ({arrived:.0%} of a block, need {need:.0%})"]
    want = _expected_end(intent, start_centroid, twin)
    dist = float(np.hypot(end[0] - want[0], end[1] - want[1]))
    moved = float(np.hypot(end[0] - start_centroid[0], end[1] - start_centroid[1]))
    tol = (GOAL_STACK_PX if intent.kind == "stack" else GOAL_PX) * views.scale
    failures = [] if dist <= tol else [
        f"picked block ended {dist:.1f} px from its goal (at most {tol:.1f})"]
    return end, dist, moved, arrived, failures


def _stay_masks(intent: Intent, views: _Views, i: int, twin: bool):
    """The masks that show block i at its start. The reference of a stack with a block of another
    colour on it: its own colour or the picked one's, since the block on top hides most of it
    (in a blurry frame the thin strip of it that still shows can vanish altogether)."""
    m0, m1 = views.pair(i)
    if intent.kind == "stack" and i == intent.place_ref and not twin:
        p0, p1 = views.pair(intent.pick)
        return np.minimum(m0 + p0, 1.0), np.minimum(m1 + p1, 1.0)
    return m0, m1


def _reappeared(intent: Intent, views: _Views, i: int, twin: bool) -> float:
    """How much of block i (share of a block) appeared as a new blob anywhere; only asked of a
    stacking reference of its own colour, whose start the block on top may cover."""
    if intent.kind != "stack" or i != intent.place_ref or twin:
        return 0.0
    m0, m1 = views.pair(i)
    new = np.clip(m1 - m0, 0.0, None)
    mass = follow_blob(new, densest_point(new, views.window), views.window)[0]
    return mass / max(disk_mass(m0, intent.start_px(i), views.window)[0], views.min_mass)


def _rule_others(intent: Intent, views: _Views, twin: bool):
    """Rule 3: every other block still stands at its start (the stacking reference: sideways)."""
    kept, moved, failures = {}, {}, []
    for i, px in zip(intent.others, intent.others_px):
        m0, m1 = _stay_masks(intent, views, i, twin)
        a, c0 = disk_mass(m0, px, views.window)
        if a < views.min_mass:
            failures.append(f"the first frame shows no block {i} at its start (x={px[0]:.0f}, "
                            f"y={px[1]:.0f}): an intent for another scene?")
            kept[i], moved[i] = 0.0, float("nan")
            continue
        kept[i] = disk_mass(m1, px, views.window)[0] / a
        c1 = follow_blob(m1, c0, views.window)[1]
        dx, dy = c1[0] - c0[0], c1[1] - c0[1]
        is_ref = intent.kind == "stack" and i == intent.place_ref
        moved[i] = float(abs(dx) if is_ref else np.hypot(dx, dy))  # a stack grows upwards
        elsewhere = _reappeared(intent, views, i, twin)
        if kept[i] < KEEP_FRACTION:
            failures.append(f"block {i} left its start (only {kept[i]:.0%} of it is still there)")
        elif moved[i] > STAY_PX * views.scale:
            failures.append(f"block {i} moved {moved[i]:.1f} px")
        elif elsewhere >= ARRIVE_FRACTION:
            failures.append(f"block {i} appeared somewhere else ({elsewhere:.0%} of it)")
    return kept, moved, failures


def _rule_on_top(intent: Intent, views: _Views, arrived: float, twin: bool) -> list[str]:
    """Rule 4 (stacking): a block on top hides part of the reference. Of another colour, the
    reference loses mass; of its own colour, less than a whole new block appears (a whole one
    means the block stands beside or behind the reference, not on it)."""
    if intent.kind != "stack":
        return []
    if twin and arrived > TWIN_MAX_FRACTION:
        return [f"a whole new block appeared at the reference ({arrived:.0%} of a block): it "
                f"stands beside it, not on top"]
    if twin:
        return []
    m0, m1 = views.pair(intent.place_ref)
    ref_px = intent.start_px(intent.place_ref)
    ref_kept = disk_mass(m1, ref_px, views.window)[0] / max(disk_mass(m0, ref_px, views.window)[0],
                                                           views.min_mass)
    if ref_kept > COVERED_FRACTION:
        return [f"the reference block is not covered ({ref_kept:.0%} of it still shows): nothing "
                f"stands on it"]
    return []


def judge(frames, intent: Intent, scale: float | None = None) -> Judgement:
    """Judge whether the video moves the intended block to the intended place, others staying.

    ``frames``: (T, H, W, 3) uint8, first frame = the observation, last = the result. ``scale``
    multiplies every pixel tolerance (default: image width / 96). The rules are in the module
    docstring; each broken one adds a sentence to ``reason``.
    """
    video = check_video(frames, intent.image_hw)
    views = _views(video, intent, video.shape[2] / REFERENCE_WIDTH if scale is None else float(scale))
    twin = _stacks_on_twin(intent, views)
    start_mass, start_c, left, fail_left = _rule_left(intent, views)
    end, goal_dist, moved, arrived, fail_goal = _rule_arrived(intent, views, start_mass, start_c, twin)
    kept, others_moved, fail_others = _rule_others(intent, views, twin)
    fail_top = [] if fail_goal else _rule_on_top(intent, views, arrived, twin)
    failures = fail_left + fail_goal + fail_top + fail_others
    if failures:
        reason = "; ".join(failures)
    else:
        reason = (f"aligned: the picked block left its start and ended {goal_dist:.1f} px from its "
                  f"goal; the other blocks moved at most {max(others_moved.values()):.1f} px")
    return Judgement(aligned=not failures, reason=reason, pick_left=float(left), pick_end_px=end,
                     pick_moved_px=moved, goal_distance_px=goal_dist, arrived=float(arrived),
                     others_kept=kept, others_moved_px=others_moved, failures=tuple(failures))


# -- validating the judge ---------------------------------------------------------------------
def other_task(episode, rng: np.random.Generator, tries: int = 30) -> Task | None:
    """A feasible task on the episode's scene that its video does *not* also do: another picked
    block, or a goal at least two block sizes away (None when no such task turns up)."""
    scene = Scene.from_dict(episode.scene)
    camera = Camera.from_dict(episode.camera)
    own = Task.from_dict(episode.task)
    own_goal = goal_position(scene, own, camera)
    for _ in range(tries):
        task = sample_task(scene, rng, camera)
        if task is None:
            return None
        far = np.linalg.norm(goal_position(scene, task, camera) - own_goal) >= 2 * BLOCK_SIZE
        if task.pick != own.pick or far:
            return task
    return None


def validate_judge(episodes, frames_per_video: int = 8, transform=None, seed: int = 0) -> dict:
    """How often the judge says "aligned" for ground truth and for videos that do something else.

    * ``gt_aligned``: each episode's frames (subsampled to ``frames_per_video``) against its own
      intent (want: near 1);
    * ``mismatched_aligned``: video i against episode i + 1's intent (want: near 0);
    * ``same_scene_other_task_aligned``: video i against another task on its own scene
      (:func:`other_task`), the harder case (want: near 0);
    * ``videos``: how many episodes; ``other_task_videos``: how many had another task.

    ``transform``: optional function applied to each (T, H, W, 3) video first (e.g. a blur, to see
    how the judge copes with blurry generated frames).
    """
    episodes = list(episodes)
    n = len(episodes)
    if n < 2:
        raise ValueError(f"validate_judge needs at least 2 episodes (one to mismatch), got {n}")
    videos = [subsample(e.frames, frames_per_video) for e in episodes]
    if transform is not None:
        videos = [transform(v) for v in videos]
    intents = [intent_of(e) for e in episodes]
    gt = [judge(v, it).aligned for v, it in zip(videos, intents)]
    mismatched = [judge(videos[i], intents[(i + 1) % n]).aligned for i in range(n)]
    rng = np.random.default_rng(seed)
    other = []
    for e, v in zip(episodes, videos):
        task = other_task(e, rng)
        if task is not None:
            intent = intent_from_task(Scene.from_dict(e.scene), task, Camera.from_dict(e.camera))
            other.append(judge(v, intent).aligned)
    return {"gt_aligned": float(np.mean(gt)), "mismatched_aligned": float(np.mean(mismatched)),
            "same_scene_other_task_aligned": float(np.mean(other)) if other else float("nan"),
            "videos": n, "other_task_videos": len(other)}

