"""The alignment judge: does a video do what was asked? (the course's stand-in for the user study).

The paper asks people whether a generated video plan follows the intended task. The course cannot
ask people about every video, so it asks a small judge whose every rule can be read and checked.
It looks only at the video's **first frame** (the real observation: every block at its start)
and its **last frame** (the result: the arm has gone home, so nothing hides the blocks), and it
knows the intent in pixels (:class:`Intent`): where each block starts, which one is to be picked,
and the pixel where the picked block's centre should end up. For stacking that is the centre of a
block resting on the reference, one block size above the reference's centre; seen by the steep
camera it lands about 4 px *above* the reference's centre in the image (the *lift*).

How it sees the blocks (soft masks, so that blurry generated frames work too):

* A palette: the scene's block colours and the table's colour (the first frame's median pixel;
  the last frame is shifted so that its median matches, in case a generated video drifts in
  colour). A block is not one rgb but a *line* of shades ``k * rgb`` (k in ``SHADE_RANGE``): the
  renderer darkens the faces turned from the light.
* Each pixel is explained, for every block colour, as a blend of one of its shades with the table
  (:func:`blend_fit`): a pixel on a block's edge, or a blurred one, is part block, part table.
  The colours share the pixel by how well they explain it (a Gaussian of the leftover rgb
  distance, normalised over the palette and a "none of these" entry), and a colour's **mask** is
  its share times the block part of its blend. Blur smears a block but keeps its mask's sum.
* A block's **mass** at a place is the sum of its colour's mask over a disk of ``WINDOW_PX``
  around it; its **centroid** is the mask-weighted mean pixel there (a blob centre). The *new*
  mask of a colour is last frame minus first frame, clipped at 0: where that colour appeared.

The rules (distances in pixels at 96 px image width, scaled with the width):

1. *The picked block left its start*: at most ``LEFT_FRACTION`` of its first-frame mass is still
   there in the last frame.
2. *It arrived at the goal*: the densest blob of new mass of its colour holds at least
   ``ARRIVE_FRACTION`` of a block, and its centroid lies within ``GOAL_PX`` (``GOAL_STACK_PX``
   for stacking) of where the block's centroid should be: the goal pixel plus the offset from
   the block's projected centre to its blob centroid, measured at its start.
3. *The other blocks stayed*: each keeps at least ``KEEP_FRACTION`` of its mass at its start and
   its centroid, followed by a few mean-shift steps, moved at most ``STAY_PX``. The reference of
   a stack is mostly hidden by the block on top, so for it "something that is not table" counts
   as mass, only its sideways (x) motion counts, and its colour must not turn up elsewhere.
4. *Stacking: the block is on top, not beside*: of another colour, the block hides the
   reference's top, so at most ``COVERED_FRACTION`` of the reference's colour is left around the
   goal pixel. A block right behind the reference would leave that top in view.

Every rule reasons by *position*, so the same code judges out-of-distribution scenes, where all
four blocks share one colour (and in-distribution scenes where two blocks do): their mask holds
all of them, and what matters is which start places emptied and where new mass appeared. One
case needs care, stacking a block on a *twin* (a block of its own colour): only the part of it
that rises above the reference is new (less than half a block), so rule 2 asks for only
``ARRIVE_TWIN_FRACTION`` and expects the new blob's centroid one lift higher, and rule 4 asks
that at most ``TWIN_MAX_FRACTION`` of a block be new (a whole new block stands beside or behind
the reference, not on it).

The middle frames are not looked at: a video in which the block jumps to the goal without being
carried passes (the judge checks the outcome, not the motion).

:func:`validate_judge` measures the judge itself on recorded episodes: ground-truth videos must be
judged aligned with their own intent, and rejected against another episode's intent and against a
different task on the same scene.

Use::

    from ttlib.eval.alignment import intent_of, intent_from_task, judge, subsample
    verdict = judge(subsample(episode.frames, 8), intent_of(episode))
    verdict.aligned, verdict.reason      # True, "aligned: the picked block left its start ..."
    judge(video, intent_from_task(scene, other_task, camera))   # any task on the same scene
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ttlib.sim.camera import Camera
from ttlib.sim.scene import BLOCK_SIZE, COLOURS, Scene
from ttlib.sim.tasks import Task, colour_twin, goal_position, sample_task

REFERENCE_WIDTH = 96          # the pixel tolerances below are for this image width

# Colour model
SHADE_RANGE = (0.4, 1.15)     # a block's pixels are k * its rgb, k in this range (lit to shaded)
COLOUR_SIGMA = 14.0           # soft membership: Gaussian of the rgb distance (0..255 units)
NONE_DISTANCE = 45.0          # a pixel this far from every blend of the palette belongs to none

# Geometry and rules, in pixels at REFERENCE_WIDTH
WINDOW_PX = 6.0               # radius of the disk where a block's mass is counted (block: ~9 px)
STAY_PX = 2.5                 # another block's centroid may move this much
GOAL_PX = 6.0                 # near tasks: the picked block's centroid within this of its goal
GOAL_STACK_PX = 4.0           # stacking: tighter, the block must sit on the reference
LEFT_FRACTION = 0.35          # picked block: at most this share of its mass still at its start
ARRIVE_FRACTION = 0.5         # the new blob at the goal holds at least this share of its mass
ARRIVE_TWIN_FRACTION = 0.2    # ...stacked on a block of its own colour: only the top part is new
TWIN_MAX_FRACTION = 0.65      # ...and well under a whole block (a whole one stands beside it)
KEEP_FRACTION = 0.6           # other blocks keep at least this share at their start
COVERED_FRACTION = 0.6        # stacking: at most this share of the reference's top shows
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


def names_a_colour_twin(episode) -> bool:
    """Whether the episode's named block has a colour twin in its scene (the same colour, the other
    shape: ``ttlib.sim.tasks.colour_twin``), so that only the prompt's shape word tells which of the
    two moves. The V+L plans failed those scenes most (0.57 aligned against 0.95 elsewhere)."""
    return colour_twin(Scene.from_dict(episode.scene), Task.from_dict(episode.task).pick) is not None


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
def table_colour(frame: np.ndarray) -> np.ndarray:
    """The table's rgb: the median pixel of the first frame (the table fills most of it)."""
    return np.median(frame.reshape(-1, 3).astype(float), axis=0)


def blend_fit(image: np.ndarray, rgb, table_rgb) -> tuple[np.ndarray, np.ndarray]:
    """Explain each pixel as ``a * (k * rgb) + (1 - a) * table``: a block's shade (k in
    SHADE_RANGE), blended with the table by the share ``a`` in [0, 1] (a pixel on a block's edge,
    or a blurred one, is part block, part table). Returns the share ``a`` (H, W) and the rgb
    distance (H, W) of the pixel from its best such blend.

    With u = a * k this is linear, ``pixel - table = u * rgb - a * table``: solved by least
    squares, then ``a`` is clipped to [0, 1] and u refitted inside its range [a k0, a k1].
    """
    c, t = np.asarray(rgb, dtype=float), np.asarray(table_rgb, dtype=float)
    p = image.astype(float)
    basis = np.stack([c, -t], axis=1)                          # (3, 2)
    share = np.clip((p - t) @ np.linalg.pinv(basis).T[:, 1], 0.0, 1.0)
    rest = p - (1.0 - share)[..., None] * t                    # what the block must explain
    u = np.clip(rest @ c / max(float(c @ c), 1e-9), share * SHADE_RANGE[0], share * SHADE_RANGE[1])
    return share, np.linalg.norm(rest - u[..., None] * c, axis=-1)


def colour_masks(image: np.ndarray, palette: list, table_rgb):
    """Soft masks (H, W) in [0, 1]: a list, how much of each pixel is each palette colour, and
    one mask of how much of it is *not table* (something stands there).

    Each colour explains a pixel as a blend with the table (:func:`blend_fit`); the colours share
    the pixel by a Gaussian of their fit's distance, normalised over the palette and a "none of
    these" entry; a colour's mask is its weight times its share of the blend. A blurred block
    keeps its mass this way: the smeared edge pixels still add up to the block.
    """
    shares, weights = [], []
    for rgb in palette:
        share, dist = blend_fit(image, rgb, table_rgb)
        shares.append(share)
        weights.append(np.exp(-0.5 * (dist / COLOUR_SIGMA) ** 2))
    total = np.sum(weights, axis=0) + np.exp(-0.5 * (NONE_DISTANCE / COLOUR_SIGMA) ** 2)
    masks = [w * a / total for w, a in zip(weights, shares)]
    table = np.sum([w * (1.0 - a) for w, a in zip(weights, shares)], axis=0) / total
    return masks, 1.0 - table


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
    r = max(round(radius), 1)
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
    """The two frames' colour masks and "not table" masks, each block's colour, the pixel scale."""

    masks0: list
    masks1: list
    occupied0: np.ndarray
    occupied1: np.ndarray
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


def match_table(frame: np.ndarray, table_rgb) -> np.ndarray:
    """The frame shifted (as float) so that its table has the colour ``table_rgb``: a generated
    video may drift in colour over time, and a tan that is a little off would otherwise be
    read as a blend of the table with some block colour, all over the image."""
    return frame.astype(float) + (np.asarray(table_rgb, dtype=float) - table_colour(frame))


def _views(video: np.ndarray, intent: Intent, scale: float) -> _Views:
    palette, of_block = _colour_groups(intent)
    table = table_colour(video[0])
    masks0, occupied0 = colour_masks(video[0], palette, table)
    masks1, occupied1 = colour_masks(match_table(video[-1], table), palette, table)
    return _Views(masks0, masks1, occupied0, occupied1, of_block, scale)


def _share(m0: np.ndarray, m1: np.ndarray, px, views: _Views) -> float:
    """The mass at ``px`` in the last frame as a share of the mass there in the first."""
    before = max(disk_mass(m0, px, views.window)[0], views.min_mass)
    return disk_mass(m1, px, views.window)[0] / before


def _stacks_on_twin(intent: Intent, views: _Views) -> bool:
    """A stacking task whose two blocks share a colour (always so in an OOD scene)."""
    same = views.of_block[intent.place_ref] == views.of_block[intent.pick]
    return intent.kind == "stack" and same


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
            f"no new blob of the picked colour appeared ({arrived:.0%} of a block, need {need:.0%})"
        ]
    want = _expected_end(intent, start_centroid, twin)
    dist = float(np.hypot(end[0] - want[0], end[1] - want[1]))
    moved = float(np.hypot(end[0] - start_centroid[0], end[1] - start_centroid[1]))
    tol = (GOAL_STACK_PX if intent.kind == "stack" else GOAL_PX) * views.scale
    failures = []
    if dist > tol:
        failures.append(f"picked block ended {dist:.1f} px from its goal (at most {tol:.1f})")
    return end, dist, moved, arrived, failures


def _stay_masks(intent: Intent, views: _Views, i: int, twin: bool):
    """The masks that show block i at its start. For the reference of a stack with a block of
    another colour on it: "not table", since the block on top hides most of it (and in a blurry
    frame the thin strip of it that still shows can all but vanish)."""
    if intent.kind == "stack" and i == intent.place_ref and not twin:
        return views.occupied0, views.occupied1
    return views.pair(i)


def _reappeared(intent: Intent, views: _Views, i: int, twin: bool) -> float:
    """How much of block i (share of a block) appeared as a new blob anywhere. Asked only of a
    stacking reference of another colour than the picked block: its start counts as kept while
    anything covers it, so this catches it having been carried off."""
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
    """Rule 4 (stacking): a block on top hides part of the reference. Of its own colour, less
    than a whole new block appears (a whole one means it stands beside or behind the reference,
    not on it); of another colour, the reference's colour is mostly gone around the goal pixel
    (its top face, which the block covers; a block right behind it would leave it in view)."""
    if intent.kind != "stack":
        return []
    if twin:
        return [] if arrived <= TWIN_MAX_FRACTION else [
            (f"a whole new block appeared at the reference ({arrived:.0%} of a block): it "
             f"stands beside it, not on top")]
    m0, m1 = views.pair(intent.place_ref)
    shows = _share(m0, m1, intent.goal_px, views)  # around its top, where the block should sit
    return [] if shows <= COVERED_FRACTION else [
        (f"the reference block's top is not covered ({shows:.0%} of it still shows): nothing "
         f"stands on it")]


def judge(frames, intent: Intent, scale: float | None = None) -> Judgement:
    """Judge whether the video moves the intended block to the intended place, others staying.

    ``frames``: (T, H, W, 3) uint8, first frame = the observation, last = the result. ``scale``
    multiplies every pixel tolerance (default: image width / 96). The rules are in the module
    docstring; each broken one adds a sentence to ``reason``.
    """
    video = check_video(frames, intent.image_hw)
    scale = video.shape[2] / REFERENCE_WIDTH if scale is None else float(scale)
    views = _views(video, intent, scale)
    twin = _stacks_on_twin(intent, views)
    start_mass, start_c, left, fail_left = _rule_left(intent, views)
    end, goal_dist, moved, arrived, fail_goal = _rule_arrived(intent, views, start_mass, start_c,
                                                              twin)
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

