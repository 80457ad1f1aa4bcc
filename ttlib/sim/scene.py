"""What is on the table: four 5 cm blocks (cubes and cylinders in 8 colours) and where they stand.

A :class:`Scene` is plain data (no simulator): the blocks' shapes, colours and poses, and whether
the scene is out of distribution (OOD). It is sampled from one integer seed, so a seed names a
scene for good, and the same seed always gives the same layout.

* In distribution, the four blocks carry four different (colour, shape) pairs, so "the red cube"
  names one block (a red cube and a red cylinder may stand side by side: then the shape matters).
* Out of distribution, all four blocks are identical in shape and colour, so language alone cannot
  say which one is meant; only position words ("the left green cube") or a gesture can.

An OOD scene made from seed s has exactly the layout of the in-distribution scene made from s; only
the blocks' looks differ (and, if its task needs resampling, the attempt number; see
``ttlib.sim.tasks.sample_episode_spec``).

Units are metres and radians; the table top is the plane z = 0 and the robot's base stands at the
origin, reaching along +x.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ttlib.sim.transforms import euler_to_quat

BLOCK_SIZE = 0.05          # edge of a cube = diameter of a cylinder = its height (the paper's 5 cm)
BLOCK_RADIUS = BLOCK_SIZE / 2
N_BLOCKS = 4

SHAPES = ("cube", "cylinder")
COLOURS = {  # RGBA, chosen to stay apart from each other, the table and the arm at 64 x 96
    "red": (0.85, 0.10, 0.10, 1.0),
    "blue": (0.10, 0.20, 0.90, 1.0),
    "green": (0.10, 0.70, 0.15, 1.0),
    "yellow": (0.95, 0.85, 0.10, 1.0),
    "magenta": (0.85, 0.15, 0.80, 1.0),
    "cyan": (0.10, 0.80, 0.85, 1.0),
    "grey": (0.50, 0.50, 0.50, 1.0),
    "black": (0.05, 0.05, 0.05, 1.0),
}

# Where block centres may be sampled (x, y ranges): inside the camera's view and comfortably inside
# the arm's top-down reach. Goal locations may lie in the slightly larger GOAL_REGION.
BLOCK_REGION = ((0.42, 0.62), (-0.16, 0.16))
GOAL_REGION = ((0.38, 0.66), (-0.20, 0.20))
MIN_BLOCK_SPACING = 2.0 * BLOCK_SIZE   # centre to centre: room for the open fingers between blocks


@dataclass(frozen=True)
class Block:
    """One block: its looks and its resting pose (centre position, yaw about z)."""

    shape: str
    colour: str
    position: tuple[float, float, float]
    yaw: float = 0.0

    def __post_init__(self):
        check_shape(self.shape)
        check_colour(self.colour)

    @property
    def orientation(self) -> tuple[float, float, float, float]:
        """Quaternion (xyzw) of the block's yaw."""
        return tuple(float(v) for v in euler_to_quat((0.0, 0.0, self.yaw)))

    @property
    def name(self) -> str:
        """The words that name it: ``"magenta cylinder"``."""
        return f"{self.colour} {self.shape}"

    def to_dict(self) -> dict:
        return {"shape": self.shape, "colour": self.colour,
                "position": [float(v) for v in self.position],
                "orientation": [float(v) for v in self.orientation], "yaw": float(self.yaw)}


@dataclass(frozen=True)
class Scene:
    """Four blocks on the table; ``ood`` when all four look the same."""

    blocks: tuple[Block, ...]
    ood: bool = False
    seed: int | None = None

    def __post_init__(self):
        if len(self.blocks) != N_BLOCKS:
            raise ValueError(f"a scene has {N_BLOCKS} blocks, got {len(self.blocks)}")
        check_layout([b.position[:2] for b in self.blocks])
        looks = {(b.colour, b.shape) for b in self.blocks}
        if self.ood and len(looks) != 1:
            raise ValueError("an OOD scene has four identical blocks (same shape and colour)")
        if not self.ood and len(looks) != N_BLOCKS:
            raise ValueError("in distribution, the four blocks need four different (colour, shape)"
                             " pairs so that a prompt can name each; pass ood=True for identical ones")

    def positions(self) -> np.ndarray:
        """(4, 3) block centres."""
        return np.array([b.position for b in self.blocks], dtype=float)

    def to_dict(self) -> dict:
        return {"blocks": [b.to_dict() for b in self.blocks], "ood": bool(self.ood),
                "seed": None if self.seed is None else int(self.seed)}

    @staticmethod
    def from_dict(d: dict) -> "Scene":
        blocks = tuple(Block(b["shape"], b["colour"], tuple(b["position"]), float(b.get("yaw", 0.0)))
                       for b in d["blocks"])
        return Scene(blocks, ood=bool(d.get("ood", False)), seed=d.get("seed"))


def check_shape(shape: str) -> str:
    if shape not in SHAPES:
        raise ValueError(f"unknown shape {shape!r}; expected one of {SHAPES}")
    return shape


def check_colour(colour: str) -> str:
    if colour not in COLOURS:
        raise ValueError(f"unknown colour {colour!r}; expected one of {tuple(COLOURS)}")
    return colour


def in_region(xy, region) -> bool:
    (x0, x1), (y0, y1) = region
    return bool(x0 <= xy[0] <= x1 and y0 <= xy[1] <= y1)


def check_layout(xys) -> None:
    """ValueError unless every block centre lies in BLOCK_REGION, MIN_BLOCK_SPACING apart."""
    xys = np.asarray(xys, dtype=float)
    for i, xy in enumerate(xys):
        if not in_region(xy, BLOCK_REGION):
            raise ValueError(f"block {i} at {tuple(np.round(xy, 3))} lies outside the workspace "
                             f"{BLOCK_REGION} (x range, y range)")
    for i in range(len(xys)):
        for j in range(i + 1, len(xys)):
            d = float(np.linalg.norm(xys[i] - xys[j]))
            if d < MIN_BLOCK_SPACING - 1e-9:
                raise ValueError(f"blocks {i} and {j} are {d:.3f} m apart; they must be at least "
                                 f"{MIN_BLOCK_SPACING} m apart (centre to centre)")


def make_scene(blocks, ood: bool | None = None, seed: int | None = None) -> Scene:
    """A scene from a hand-written list ``[(colour, shape, (x, y), yaw), ...]`` of four blocks.

    Checks everything (colours, shapes, workspace, spacing) and raises ValueError before anything
    is simulated. ``ood`` defaults to whether all four blocks look the same.
    """
    out = []
    for spec in blocks:
        colour, shape, xy = spec[0], spec[1], spec[2]
        yaw = float(spec[3]) if len(spec) > 3 else 0.0
        out.append(Block(check_shape(shape), check_colour(colour),
                         (float(xy[0]), float(xy[1]), BLOCK_RADIUS), yaw))
    if ood is None:
        ood = len({(b.colour, b.shape) for b in out}) == 1
    return Scene(tuple(out), ood=bool(ood), seed=seed)


def sample_layout(rng: np.random.Generator) -> np.ndarray:
    """(4, 2) block centres, uniform in BLOCK_REGION and MIN_BLOCK_SPACING apart (rejection)."""
    (x0, x1), (y0, y1) = BLOCK_REGION
    while True:
        xys = []
        for _ in range(200):
            xy = rng.uniform((x0, y0), (x1, y1))
            if all(np.linalg.norm(xy - q) >= MIN_BLOCK_SPACING for q in xys):
                xys.append(xy)
                if len(xys) == N_BLOCKS:
                    return np.array(xys)


def sample_scene(rng: np.random.Generator, ood: bool = False, seed: int | None = None) -> Scene:
    """A random scene: layout first, then looks (so OOD and in-distribution share layouts)."""
    xys = sample_layout(rng)
    yaws = rng.uniform(-np.pi / 4, np.pi / 4, size=N_BLOCKS)
    pairs = [(c, s) for c in COLOURS for s in SHAPES]
    chosen = rng.choice(len(pairs), size=N_BLOCKS, replace=False)
    looks = [pairs[i] for i in chosen]
    if ood:
        looks = [looks[0]] * N_BLOCKS
    blocks = tuple(Block(shape, colour, (float(x), float(y), BLOCK_RADIUS),
                         float(yaw) if shape == "cube" else 0.0)
                   for (colour, shape), (x, y), yaw in zip(looks, xys, yaws))
    return Scene(blocks, ood=ood, seed=seed)
