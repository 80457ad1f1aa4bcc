"""Tasks (which block goes where), their goal locations, and the prompts that say them.

A :class:`Task` relates two blocks of a scene: ``pick`` is moved, ``place_ref`` stays, and
``relation`` is one of

* near tasks: ``in_front_of``, ``behind``, ``left_of``, ``right_of``;
* the stack task: ``on_top_of``.

Directions are those of the camera image (see ``ttlib.sim.camera``): left and right as a viewer of
the image sees them, "in front of" = nearer to the camera, "behind" = further from it.

Goal locations (:func:`goal_position`), where the picked block's centre should end up:

* near: the reference block's start position moved ``NEAR_OFFSET`` = 2 block diameters (10 cm)
  along the relation's direction on the table, at resting height (z = one block radius);
* stack: right above the reference block's start position, one block diameter higher (resting on
  its top face).

A task is *feasible* (:func:`check_task`, ValueError otherwise) when the goal lies in the reachable
``GOAL_REGION``, keeps ``GOAL_CLEARANCE`` from every other block (so the open fingers fit), and is
not already met at the start (a near goal must lie more than the near-place tolerance of 3
diameters from the picked block, or "success" would need no motion).

Prompts:

* regular: ``"stack the magenta cylinder on top of the black cube"``,
  ``"put the red cube to the left of the blue cylinder"``;
* deictic: the task's verb + "this to there", the paper's rule: ``"put this to there"``,
  ``"stack this to there"`` (:data:`DEICTIC_PROMPTS`);
* OOD scenes (four identical blocks): the regular prompt with a position adjective that singles a
  block out in the image, ``"stack the right green cube on top of the left green cube"``. The
  adjective (left, right, front, back) is chosen from image-space order: a block is "the left" one
  only if its centre is left of every other block's by at least ``ADJECTIVE_MARGIN_PX`` pixels (at
  96 px width). An OOD task whose blocks cannot both be named so is never sampled.
"""
from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np

from ttlib.sim.camera import Camera
from ttlib.sim.scene import (BLOCK_RADIUS, BLOCK_SIZE, COLOURS, GOAL_REGION, SHAPES, Scene,
                             in_region, sample_scene)

NEAR_RELATIONS = ("in_front_of", "behind", "left_of", "right_of")
STACK_RELATIONS = ("on_top_of",)
RELATIONS = NEAR_RELATIONS + STACK_RELATIONS
RELATION_WORDS = {"in_front_of": "in front of", "behind": "behind", "left_of": "to the left of",
                  "right_of": "to the right of", "on_top_of": "on top of"}
RELATION_AXIS = {"in_front_of": "front", "behind": "behind", "left_of": "left", "right_of": "right"}
VERBS = {"in_front_of": "put", "behind": "put", "left_of": "put", "right_of": "put",
         "on_top_of": "stack"}
DEICTIC_PROMPTS = {"put": "put this to there", "stack": "stack this to there"}

NEAR_OFFSET = 2 * BLOCK_SIZE            # goal distance from the reference block, near tasks
GOAL_CLEARANCE = 1.8 * BLOCK_SIZE       # goal to any block other than the picked and the reference
NEAR_DONE_RADIUS = 3 * BLOCK_SIZE       # the near-place tolerance: a start inside it is "already done"
ADJECTIVE_MARGIN_PX = 6.0               # at 96 px image width; scaled with the width
ADJECTIVES = ("left", "right", "front", "back")


@dataclass(frozen=True)
class Task:
    """Move block ``pick`` into ``relation`` with block ``place_ref`` (indices into scene.blocks)."""

    relation: str
    pick: int
    place_ref: int

    def __post_init__(self):
        check_relation(self.relation)

    @property
    def kind(self) -> str:
        """``"near"`` or ``"stack"``: which place-success rule applies."""
        return "stack" if self.relation in STACK_RELATIONS else "near"

    @property
    def verb(self) -> str:
        return VERBS[self.relation]

    def to_dict(self) -> dict:
        return {"relation": self.relation, "pick": int(self.pick), "place_ref": int(self.place_ref),
                "kind": self.kind}

    @staticmethod
    def from_dict(d: dict) -> "Task":
        return Task(d["relation"], int(d["pick"]), int(d["place_ref"]))


def check_relation(relation: str) -> str:
    if relation not in RELATIONS:
        raise ValueError(f"unknown relation {relation!r}; expected one of {RELATIONS}")
    return relation


def goal_position(scene: Scene, task: Task, camera: Camera | None = None) -> np.ndarray:
    """Where the picked block's centre should end up (3,), from the blocks' start positions."""
    camera = camera or Camera()
    ref = np.asarray(scene.blocks[task.place_ref].position, dtype=float)
    if task.kind == "stack":
        return ref + np.array([0.0, 0.0, BLOCK_SIZE])
    axis = camera.table_axes()[RELATION_AXIS[task.relation]]
    goal = ref + NEAR_OFFSET * axis
    goal[2] = BLOCK_RADIUS
    return goal


def task_problem(scene: Scene, task: Task, camera: Camera | None = None) -> str | None:
    """Why a task cannot be done in a scene (a sentence), or None when it is feasible."""
    n = len(scene.blocks)
    for name, i in (("pick", task.pick), ("place_ref", task.place_ref)):
        if not (isinstance(i, (int, np.integer)) and 0 <= i < n):
            return f"{name}={i!r} is not a block index (0 to {n - 1})"
    if task.pick == task.place_ref:
        return "a block cannot be placed relative to itself (pick == place_ref)"
    goal = goal_position(scene, task, camera)
    if not in_region(goal[:2], GOAL_REGION):
        return (f"the goal {tuple(np.round(goal, 3))} lies outside the reachable region "
                f"{GOAL_REGION} (x range, y range)")
    pos = scene.positions()
    if task.kind == "near":
        for j in range(n):
            if j not in (task.pick, task.place_ref):
                d = float(np.linalg.norm(pos[j, :2] - goal[:2]))
                if d < GOAL_CLEARANCE:
                    return f"the goal is {d:.3f} m from block {j}: no room to put a block there"
        if np.linalg.norm(pos[task.pick, :2] - goal[:2]) <= NEAR_DONE_RADIUS:
            return "the picked block already stands within the near-place tolerance of the goal"
    return None


def check_task(scene: Scene, task: Task, camera: Camera | None = None) -> Task:
    """The task itself, or ValueError saying why it is infeasible (before anything is simulated)."""
    problem = task_problem(scene, task, camera)
    if problem:
        raise ValueError(f"infeasible task {task}: {problem}")
    return task


def find_block(scene: Scene, colour: str, shape: str) -> int:
    """Index of the one block of this colour and shape (ValueError if unknown, absent or ambiguous)."""
    if colour not in COLOURS:
        raise ValueError(f"unknown colour {colour!r}; expected one of {tuple(COLOURS)}")
    if shape not in SHAPES:
        raise ValueError(f"unknown shape {shape!r}; expected one of {SHAPES}")
    hits = [i for i, b in enumerate(scene.blocks) if (b.colour, b.shape) == (colour, shape)]
    if not hits:
        raise ValueError(f"there is no {colour} {shape} in this scene")
    if len(hits) > 1:
        raise ValueError(f"there are {len(hits)} {colour} {shape}s in this scene; give an index")
    return hits[0]


def make_task(scene: Scene, relation: str, pick, place_ref, camera: Camera | None = None) -> Task:
    """A checked task; ``pick``/``place_ref`` are indices or ``(colour, shape)`` pairs."""
    check_relation(relation)
    if not isinstance(pick, (int, np.integer)):
        pick = find_block(scene, *pick)
    if not isinstance(place_ref, (int, np.integer)):
        place_ref = find_block(scene, *place_ref)
    return check_task(scene, Task(relation, int(pick), int(place_ref)), camera)


# -- prompts ------------------------------------------------------------------------------------
def position_adjectives(scene: Scene, camera: Camera | None = None) -> dict[int, str]:
    """For each block that a position word singles out in the image, its clearest such word."""
    camera = camera or Camera()
    xy = np.asarray(camera.project(scene.positions()))
    margin = ADJECTIVE_MARGIN_PX * camera.width / 96.0
    best: dict[int, tuple[float, str]] = {}
    for adj in ADJECTIVES:
        key = {"left": -xy[:, 0], "right": xy[:, 0], "back": -xy[:, 1], "front": xy[:, 1]}[adj]
        order = np.argsort(-key, kind="stable")
        lead = float(key[order[0]] - key[order[1]])
        if lead >= margin and lead > best.get(int(order[0]), (-1.0, ""))[0]:
            best[int(order[0])] = (lead, adj)
    return {i: adj for i, (_, adj) in best.items()}


def block_phrase(scene: Scene, i: int, camera: Camera | None = None) -> str:
    """The words for block i: ``"red cube"``, or in an OOD scene ``"left green cube"``."""
    name = scene.blocks[i].name
    if not scene.ood:
        return name
    adj = position_adjectives(scene, camera).get(i)
    if adj is None:
        raise ValueError(f"block {i} of this OOD scene cannot be singled out by left/right/front/back")
    return f"{adj} {name}"


def regular_prompt(scene: Scene, task: Task, camera: Camera | None = None) -> str:
    """``"put the red cube to the left of the blue cylinder"``."""
    return (f"{task.verb} the {block_phrase(scene, task.pick, camera)} {RELATION_WORDS[task.relation]}"
            f" the {block_phrase(scene, task.place_ref, camera)}")


def deictic_prompt(task: Task) -> str:
    """``"put this to there"`` / ``"stack this to there"``: the verb + "this to there"."""
    return DEICTIC_PROMPTS[task.verb]


# -- sampling -----------------------------------------------------------------------------------
def sample_task(scene: Scene, rng: np.random.Generator, camera: Camera | None = None,
                avoid_pick: int | None = None) -> Task | None:
    """A random feasible task (relations in random order, then block pairs), or None if none is.

    In an OOD scene only pairs whose two blocks both have a position adjective are used.
    ``avoid_pick``: a block the task must not pick (a second task on the same scene, below).
    """
    named = position_adjectives(scene, camera) if scene.ood else None
    pairs = [pr for pr in itertools.permutations(range(len(scene.blocks)), 2) if pr[0] != avoid_pick]
    for r in rng.permutation(len(RELATIONS)):
        for k in rng.permutation(len(pairs)):
            pick, ref = pairs[k]
            if named is not None and (pick not in named or ref not in named):
                continue
            task = Task(RELATIONS[r], int(pick), int(ref))
            if task_problem(scene, task, camera) is None:
                return task
    return None


def second_task_spec(seed: int, ood: bool | None = None,
                     camera: Camera | None = None) -> tuple[Scene, Task | None]:
    """The scene of ``seed`` (as :func:`sample_episode_spec` makes it) and a second task on it that
    picks another block than the seed's own task (drawn from ``default_rng([seed, 2])``; None if the
    scene has no such task). The video model's counterfactual data: the same first frame with a
    second prompt naming another block, so the first frame alone no longer decides which one moves."""
    scene, first = sample_episode_spec(seed, ood, camera)
    return scene, sample_task(scene, np.random.default_rng([int(seed), 2]), camera, avoid_pick=first.pick)


def colour_twin(scene: Scene, i: int) -> int | None:
    """The other block of block i's colour (the other shape: a scene never repeats a look), or None.
    In an in-distribution scene this block is the one only the shape word tells apart from i."""
    if scene.ood:
        return None
    twins = [j for j, b in enumerate(scene.blocks) if j != i and b.colour == scene.blocks[i].colour]
    return twins[0] if twins else None


def twin_task_spec(seed: int, ood: bool | None = None,
                   camera: Camera | None = None) -> tuple[Scene, Task | None]:
    """The scene of ``seed`` and a task that picks the *colour twin* of the seed's own pick (same
    colour, other shape), or None when the pick has no twin or no such task is feasible.

    Why: the video model's misaligned plans moved the pick's twin (4 of the 6 that moved a
    wrong block, 64 test scenes): it tells blocks apart by colour more than by shape. With the first
    task's episode this gives one first frame and two prompts that differ in the shape word, so only
    that word says which block moves. Kept as close to the first task as is feasible: the same
    relation and reference; when the twin *is* the reference, the two swap roles ("stack the blue
    cube on the blue cylinder" beside "... the blue cylinder on the blue cube"); else another
    relation or reference, drawn from ``default_rng([seed, 3])``.
    """
    scene, first = sample_episode_spec(seed, ood, camera)
    twin = colour_twin(scene, first.pick)
    if twin is None:
        return scene, None
    ref = first.pick if twin == first.place_ref else first.place_ref
    candidates = [Task(first.relation, twin, ref)]
    rng = np.random.default_rng([int(seed), 3])
    others = [j for j in range(len(scene.blocks)) if j != twin]
    for r in rng.permutation(len(RELATIONS)):
        for k in rng.permutation(len(others)):
            candidates.append(Task(RELATIONS[r], twin, int(others[k])))
    for task in candidates:
        if task_problem(scene, task, camera) is None:
            return scene, task
    return scene, None


def is_ood_seed(seed: int) -> bool:
    """The default OOD rule: a seed in ``config.seed_range("ood_test")`` makes an OOD scene."""
    from ttlib import config

    lo, hi = config.seed_range("ood_test")
    return lo <= int(seed) < hi


def sample_episode_spec(seed: int, ood: bool | None = None,
                        camera: Camera | None = None) -> tuple[Scene, Task]:
    """The scene and task of one seed. ``ood=None``: OOD iff the seed lies in the ood_test range.

    Attempt k draws the layout from ``default_rng([seed, k])`` and the task from
    ``default_rng([seed, k, 1])``; the first attempt with a feasible (and, for OOD, nameable) task
    wins. So seed s gives the same layout in and out of distribution whenever attempt 0 works.
    """
    if ood is None:
        ood = is_ood_seed(seed)
    for attempt in itertools.count():
        scene = sample_scene(np.random.default_rng([int(seed), attempt]), ood=bool(ood), seed=int(seed))
        task = sample_task(scene, np.random.default_rng([int(seed), attempt, 1]), camera)
        if task is not None:
            return scene, task
