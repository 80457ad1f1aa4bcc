"""Generic tabletop motion for the video model's stage 0: the arm wanders, pushes, drops and places.

The paper starts from Stable Video Diffusion, which has seen how things move on the internet before
it is fine-tuned on robot videos. The course's stand-in is stage 0: a base image-to-video model
trained without text on *generic motion* in the tabletop world, so that stage 1 (pick-and-place
demonstrations with prompts) starts from a model that already knows how the arm moves and how
blocks slide, fall and settle. This module makes that data. One seed names one episode; the seed's
random generator picks one behaviour (shares in :data:`BEHAVIOURS`):

* ``wander``: the arm tours 2 to 4 random waypoints above the table (0.6 to 1 m from home and back;
  random yaw, speed and pauses), the gripper opening or closing at random, and touches nothing;
* ``push``: the closed gripper comes down beside a random block and sweeps through it, so the block
  slides 5 to 12 cm (it may bump into another block: that is generic motion too);
* ``drop``: grasp a random block as the expert does, carry it to a random free spot of the goal
  region, turning it a little, and open the fingers 5 to 10 cm above the table, so it falls;
* ``pick_place``: the same, but set the block down gently on the random spot (not a task's goal).

Every behaviour ends by going straight up and back to the expert's home pose, so the last frames
show the result unhidden, and lasts about 60 to 100 control steps at 10 Hz, like a demonstration.

Generic motion need not succeed: a grasp that closes on nothing, a block that slips, a move that
IK cannot reach or that does not converge in time only *ends the behaviour early* (the arm goes
home and the episode is kept; ``task["ended_early"]`` says why). An episode is *discarded* (the
recorder lists it as failed) only when the simulation itself goes wrong: a non-finite or exploding
state, a block off the table, an arm that stays blocked, or an arm that cannot get back home.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np

from ttlib.data.episodes import Episode
from ttlib.sim.demo import IK_TOLERANCE, StepFilm, recording_config
from ttlib.sim.expert import (CARRY_Z, CLOSE_STEPS, FAST, GRASP_DZ, HOME_POS, HOMEWARD, HOVER_Z,
                              OPEN_STEPS, PHASE_TIMEOUT, RELEASE_DZ, RETREAT_Z, SLOW, SLOW_ZONE,
                              action_towards, grasp_yaw)
from ttlib.sim.robot import GRIPPER_CLOSED, GRIPPER_OPEN
from ttlib.sim.scene import (BLOCK_RADIUS, BLOCK_SIZE, GOAL_REGION, Scene, in_region,
                             sample_scene)
from ttlib.sim.transforms import wrap_angle, yaw_of
from ttlib.sim.world import TABLE_CENTRE, TABLE_HALF_EXTENTS, World

MOTION_VERSION = 1      # bump when a behaviour changes: part of a motion folder's configuration
MOTION_STREAM = 0x6D6F  # rng streams [seed, MOTION_STREAM, k]: apart from the demos' [seed, attempt]
BEHAVIOURS = {          # name -> share. Object motion (pushes, drops) is what the demos never show
    "wander": 0.2, "push": 0.3, "drop": 0.3, "pick_place": 0.2,
}

REACH_TOL = 0.006       # metres: a waypoint is reached within this distance
YAW_TOL = 0.03          # radians: and within this yaw
HOME_TOL = 0.01         # metres (and HOME_YAW_TOL radians): the arm is back home
HOME_YAW_TOL = 0.05
MAX_STEPS = 140         # a behaviour still running after this many steps ends early (goes home)

# wander
WANDER_REGION = ((0.32, 0.66), (-0.22, 0.22), (0.07, 0.20))   # x, y, z of waypoints (above blocks)
WANDER_WAYPOINTS = (2, 4)        # inclusive
WANDER_SPEED = (0.010, 0.020)    # metres per step
WANDER_HOLD = (2, 6)             # steps to pause at a waypoint (inclusive)
WANDER_YAW = np.pi / 3           # waypoint yaw in [-WANDER_YAW, WANDER_YAW]
WANDER_PATH = (0.6, 1.0)         # metres, home to home: other tours are drawn again (~60-100 steps)
WANDER_TRIES = 20

# push (geometry measured on the Panda: closed fingertips reach ~1.5 cm from link 11 sideways and
# 1.1 cm below it; the hand's underside is 3.5 cm above it)
PUSH_Z = 0.025                   # link 11 height while pushing: fingertips 1.4 cm above the table
PUSH_START = 0.065               # start this far from the block centre (clears a turned cube's corner)
PUSH_CONTACT = 0.042             # link 11 to the pushed block's centre while in contact
PUSH_DISTANCE = (0.05, 0.12)     # how far the block slides
PUSH_SPEED = (0.005, 0.009)      # metres per step while sweeping
PUSH_HOLD = (2, 5)               # steps to pause before and after the sweep (inclusive)
PUSH_APPROACH_SPEED = (0.009, FAST)   # metres per step to the start point
PUSH_BACKOFF = 0.02              # draw back this far before lifting, so the fingers do not drag the block
PUSH_CLEARANCE = 0.07            # the start point keeps this far from every other block's centre
PUSH_TRIES = 40

# drop and pick_place
DROP_HEIGHT = (0.05, 0.10)       # the block's bottom this far above the table when it is let go
FALL_STEPS = 3                   # extra open steps after a drop: the block falls and settles
SPOT_CLEARANCE = 0.09            # a drop / place spot keeps this far from the other blocks' centres
SPOT_MIN_TRAVEL = 0.08           # and at least this far from the block's own start
SPOT_TRIES = 60
CARRY_TURN = np.pi / 4           # the hand turns the carried block by up to this much

# a simulation gone wrong (the episode is discarded)
MAX_BLOCK_JUMP = 0.2             # metres in one control step (a 10 cm fall moves ~14 cm in the worst step)
BLOCKED_ERROR = 0.03             # metres of tracking error ...
BLOCKED_STEPS = 5                # ... this many steps in a row: the arm is blocked


@dataclass
class Move:
    """One leg of a script: steer the end effector to a target, then hold there ``hold`` steps.

    ``target(obs)`` is re-read every step (a block that moved is followed) unless ``freeze``, when
    it is read once on entry ("straight up from here"). ``yaw``: a number, a function of the
    observation, or None for the yaw at entry plus ``turn``. ``check(obs)`` runs every step and
    ``arrive(obs)`` once at the end; either may return a reason to end the behaviour early.
    """

    name: str
    target: Callable[[dict], np.ndarray]
    gripper: float
    speed: float
    yaw: float | Callable[[dict], float] | None = None
    turn: float = 0.0
    hold: int = 0
    freeze: bool = False
    slow_near: bool = False
    tol: float = REACH_TOL
    yaw_tol: float = YAW_TOL
    check: Callable[[dict], str | None] | None = None
    arrive: Callable[[dict], str | None] | None = None


def choose_behaviour(rng: np.random.Generator) -> str:
    """One behaviour name, drawn with the shares of :data:`BEHAVIOURS`."""
    names = list(BEHAVIOURS)
    p = np.array([BEHAVIOURS[n] for n in names], float)
    return names[int(rng.choice(len(names), p=p / p.sum()))]


def _pos(obs) -> np.ndarray:
    return np.asarray(obs["ee_pose"][:3], float)


def _fixed(point) -> Callable[[dict], np.ndarray]:
    point = np.asarray(point, float)
    return lambda obs: point


def _clearance(xy, others) -> float:
    """Distance from a point to the nearest of some block centres (inf if none)."""
    if len(others) == 0:
        return float("inf")
    return float(np.min(np.linalg.norm(np.asarray(others)[:, :2] - xy, axis=1)))


def sample_spot(rng: np.random.Generator, positions: np.ndarray, pick: int) -> np.ndarray:
    """A random free (x, y) in GOAL_REGION for block ``pick``: clear of the others, away from its start.

    Falls back to the roomiest candidate when no sample is free (a crowded table is still fine).
    """
    (x0, x1), (y0, y1) = GOAL_REGION
    others = np.delete(positions, pick, axis=0)
    best, best_room = None, -1.0
    for _ in range(SPOT_TRIES):
        xy = rng.uniform((x0, y0), (x1, y1))
        room = _clearance(xy, others)
        if np.linalg.norm(xy - positions[pick, :2]) < SPOT_MIN_TRAVEL:
            room = min(room, 0.0)
        if room >= SPOT_CLEARANCE:
            return xy
        if room > best_room:
            best, best_room = xy, room
    return best


def sample_push(rng: np.random.Generator, positions: np.ndarray):
    """(block, start xy, end xy, yaw) of a feasible push, or None when no block can be pushed.

    The block's destination stays in GOAL_REGION and the start point, where the closed fingers
    come down, keeps PUSH_CLEARANCE from the other blocks. Blocks are tried in random order.
    """
    for i in rng.permutation(len(positions)):
        centre, others = positions[i, :2], np.delete(positions, i, axis=0)
        for _ in range(PUSH_TRIES):
            angle = rng.uniform(-np.pi, np.pi)
            dist = rng.uniform(*PUSH_DISTANCE)
            d = np.array([np.cos(angle), np.sin(angle)])
            start = centre - PUSH_START * d
            if in_region(centre + dist * d, GOAL_REGION) and _clearance(start, others) >= PUSH_CLEARANCE:
                end = centre + (dist - PUSH_CONTACT) * d
                # the fingers' closing axis across the push, so both fingers meet the block
                yaw = float(wrap_angle(angle)) if abs(angle) <= np.pi / 2 else float(wrap_angle(angle + np.pi))
                return int(i), start, end, yaw
    return None


def sample_tour(rng: np.random.Generator) -> np.ndarray:
    """(n, 3) wander waypoints, n in WANDER_WAYPOINTS, whose tour from home and back is WANDER_PATH long.

    Two waypoints next to home would make a 30-step episode, four far apart a 130-step one; such
    tours are drawn again (the one nearest the range is kept if none falls in it).
    """
    (x0, x1), (y0, y1), (z0, z1) = WANDER_REGION
    best, best_miss = None, np.inf
    for _ in range(WANDER_TRIES):
        n = int(rng.integers(WANDER_WAYPOINTS[0], WANDER_WAYPOINTS[1] + 1))
        points = rng.uniform((x0, y0, z0), (x1, y1, z1), size=(n, 3))
        tour = np.vstack([HOME_POS, points, HOME_POS])
        length = float(np.sum(np.linalg.norm(np.diff(tour, axis=0), axis=1)))
        miss = max(WANDER_PATH[0] - length, length - WANDER_PATH[1], 0.0)
        if miss == 0.0:
            return points
        if miss < best_miss:
            best, best_miss = points, miss
    return best


class MotionScript:
    """Plays one generic behaviour. Call :meth:`act` with each observation until :attr:`done`.

    The same interface as :class:`ttlib.sim.expert.ScriptedExpert`. ``behaviour`` forces one (else
    the rng draws it). ``ended_early`` says why a behaviour stopped short (the episode is still
    good); ``failed`` why the episode must be discarded (the arm could not get back home).
    """

    def __init__(self, scene: Scene, rng: np.random.Generator, behaviour: str | None = None):
        if behaviour is not None and behaviour not in BEHAVIOURS:
            raise ValueError(f"unknown behaviour {behaviour!r}; expected one of {tuple(BEHAVIOURS)}")
        self.scene = scene
        self.behaviour = behaviour or choose_behaviour(rng)
        self.positions = scene.positions()
        self.yaw = 0.0                       # the yaw last commanded
        self.hand_offset = np.array([0.0, 0.0, GRASP_DZ])   # ee - block, measured while carrying
        self.ended_early: str | None = None
        self.failed: str | None = None
        self.finished = False
        self.steps = 0
        plan = self._plan(rng)
        self.home_from = len(plan)           # moves from here on take the arm home
        self.plan = plan + self._home_moves()
        self.i, self.move_steps, self.held = 0, 0, 0
        self._frozen, self._entry_yaw = None, 0.0

    @property
    def done(self) -> bool:
        return self.finished or self.failed is not None

    @property
    def going_home(self) -> bool:
        """The behaviour is over (played out or ended early): the arm is on its way home."""
        return self.i >= self.home_from

    # -- plans ----------------------------------------------------------------------------------
    def _plan(self, rng) -> list[Move]:
        if self.behaviour == "push":
            push = sample_push(rng, self.positions)
            if push is not None:
                return self._push_moves(rng, *push)
            self.behaviour = "wander"        # no block can be pushed on this table (rare)
        if self.behaviour == "wander":
            return self._wander_moves(rng)
        pick = int(rng.integers(len(self.positions)))
        spot = sample_spot(rng, self.positions, pick)
        turn = float(rng.uniform(-CARRY_TURN, CARRY_TURN))
        if self.behaviour == "drop":
            height = float(rng.uniform(*DROP_HEIGHT))
            return self._carry_moves(pick, spot, turn, BLOCK_RADIUS + height, OPEN_STEPS + FALL_STEPS)
        return self._carry_moves(pick, spot, turn, BLOCK_RADIUS + RELEASE_DZ, OPEN_STEPS)

    def _wander_moves(self, rng) -> list[Move]:
        """Random waypoints above the blocks, each with its own yaw, gripper, speed and pause."""
        moves = []
        for k, point in enumerate(sample_tour(rng)):
            grip = GRIPPER_OPEN if rng.random() < 0.5 else GRIPPER_CLOSED
            moves.append(Move(f"waypoint {k}", _fixed(point), grip, float(rng.uniform(*WANDER_SPEED)),
                              yaw=float(rng.uniform(-WANDER_YAW, WANDER_YAW)),
                              hold=int(rng.integers(WANDER_HOLD[0], WANDER_HOLD[1] + 1))))
        return moves

    def _push_moves(self, rng, block: int, start, end, yaw: float) -> list[Move]:
        """Closed gripper down beside the block, then a straight sweep through where it stands."""
        speed = float(rng.uniform(*PUSH_SPEED))
        approach = float(rng.uniform(*PUSH_APPROACH_SPEED))
        before, after = (int(rng.integers(PUSH_HOLD[0], PUSH_HOLD[1] + 1)) for _ in range(2))
        back = end - PUSH_BACKOFF * (end - start) / np.linalg.norm(end - start)
        return [Move("above the push", _fixed(np.r_[start, HOVER_Z]), GRIPPER_CLOSED, approach, yaw=yaw),
                Move("down beside the block", _fixed(np.r_[start, PUSH_Z]), GRIPPER_CLOSED, approach,
                     slow_near=True, hold=before),
                Move("push", _fixed(np.r_[end, PUSH_Z]), GRIPPER_CLOSED, speed, hold=after),
                Move("draw back", _fixed(np.r_[back, PUSH_Z]), GRIPPER_CLOSED, SLOW)]

    def _carry_moves(self, pick: int, spot, turn: float, release_z: float, open_steps: int) -> list[Move]:
        """The expert's grasp, a carry to ``spot`` turning by ``turn``, and a release at ``release_z``.

        ``release_z`` is the block centre's height when the fingers open: resting height plus
        RELEASE_DZ sets it down, higher drops it.
        """
        shape = self.scene.blocks[pick].shape
        start_z = float(self.positions[pick, 2])
        block = lambda obs: np.asarray(obs["block_poses"][pick], float)

        def closed_on_block(obs):
            return None if obs["finger_width"] >= 0.6 * BLOCK_SIZE else "the fingers closed on nothing"

        def lifted(obs):
            return None if block(obs)[2] - start_z >= BLOCK_SIZE else "the block was not lifted"

        def holding(obs):
            if block(obs)[2] - start_z < BLOCK_SIZE:
                return "the block slipped out of the fingers"
            self.hand_offset = _pos(obs) - block(obs)[:3]
            return None

        return [
            Move("approach", lambda o: np.r_[block(o)[:2], HOVER_Z], GRIPPER_OPEN, FAST,
                 yaw=lambda o: grasp_yaw(block(o)[3:], shape, 0.0)),
            Move("descend", lambda o: block(o)[:3] + [0.0, 0.0, GRASP_DZ], GRIPPER_OPEN, FAST,
                 slow_near=True, tol=0.004),
            Move("close", _pos, GRIPPER_CLOSED, 0.0, freeze=True, hold=CLOSE_STEPS,
                 arrive=closed_on_block),
            Move("lift", lambda o: np.r_[_pos(o)[:2], CARRY_Z], GRIPPER_CLOSED, FAST, freeze=True,
                 tol=0.01, arrive=lifted),
            # the hand goes where the *block* is over the spot (its offset in the hand added)
            Move("carry", lambda o: np.r_[spot + self.hand_offset[:2], CARRY_Z], GRIPPER_CLOSED,
                 FAST, turn=turn, check=holding),
            Move("lower", lambda o: np.r_[spot, release_z] + self.hand_offset, GRIPPER_CLOSED,
                 FAST, slow_near=True, tol=0.004),
            Move("release", _pos, GRIPPER_OPEN, 0.0, freeze=True, hold=open_steps),
        ]

    @staticmethod
    def _home_moves() -> list[Move]:
        """Straight up (clear of the blocks), then back to the expert's start pose, hand open."""
        return [Move("retreat", lambda o: np.r_[_pos(o)[:2], max(_pos(o)[2], RETREAT_Z)],
                     GRIPPER_OPEN, FAST, freeze=True, tol=0.01, yaw_tol=np.inf),
                Move("home", _fixed(HOME_POS), GRIPPER_OPEN, HOMEWARD, yaw=0.0, tol=HOME_TOL,
                     yaw_tol=HOME_YAW_TOL)]

    # -- control --------------------------------------------------------------------------------
    def abandon(self, why: str) -> None:
        """End the behaviour early and go home; if already on the way home, the episode has failed."""
        where = f"{why} (move {self.plan[self.i].name if self.i < len(self.plan) else 'none'}, step {self.steps})"
        if self.going_home:
            self.failed = f"the arm could not get back home: {where}"
            return
        self.ended_early = self.ended_early or where
        self.plan = self.plan[:self.i] + self._home_moves()
        self.home_from = self.i
        self._enter()

    def _enter(self) -> None:
        self.move_steps, self.held, self._frozen = 0, 0, None
        self._entry_yaw = self.yaw

    def _target(self, mv: Move, obs) -> tuple[np.ndarray, float]:
        if mv.freeze:
            if self._frozen is None:
                self._frozen = np.asarray(mv.target(obs), float)
            tgt = self._frozen
        else:
            tgt = np.asarray(mv.target(obs), float)
        if mv.yaw is None:
            yaw = float(wrap_angle(self._entry_yaw + mv.turn))
        else:
            yaw = float(mv.yaw(obs) if callable(mv.yaw) else mv.yaw)
        return tgt, yaw

    def act(self, obs: dict) -> np.ndarray:
        """The next 7D action; also advances the plan (check :attr:`done` after)."""
        ee = np.asarray(obs["ee_pose"], float)
        pos, yaw_now = ee[:3], yaw_of(ee[3:7])
        if self.done:
            return action_towards(ee, pos, self.yaw, GRIPPER_OPEN, 0.0)
        for _ in range(2 * len(self.plan) + 2):   # a move may finish at once and hand over
            if self.i >= len(self.plan):
                self.finished = True
                return action_towards(ee, pos, self.yaw, GRIPPER_OPEN, 0.0)
            mv = self.plan[self.i]
            why = mv.check(obs) if mv.check else None
            if why:
                self.abandon(why)
                if self.done:
                    return action_towards(ee, pos, self.yaw, GRIPPER_OPEN, 0.0)
                continue
            tgt, yaw = self._target(mv, obs)
            dist = float(np.linalg.norm(tgt - pos))
            if self.held or (dist < mv.tol and abs(wrap_angle(yaw - yaw_now)) < mv.yaw_tol):
                if self.held >= mv.hold:
                    why = mv.arrive(obs) if mv.arrive else None
                    self.yaw = yaw
                    if why:
                        self.abandon(why)
                    else:
                        self.i += 1
                        self._enter()
                    continue
                self.held += 1
            speed = SLOW if (mv.slow_near and dist < SLOW_ZONE) else mv.speed
            a = action_towards(ee, tgt, yaw, mv.gripper, speed)
            self.yaw = yaw
            break
        else:  # cannot happen with a finite plan; stay put rather than loop
            return action_towards(ee, pos, self.yaw, GRIPPER_OPEN, 0.0)
        self.move_steps += 1
        self.steps += 1
        if self.move_steps > PHASE_TIMEOUT:
            self.abandon(f"the move did not converge in {PHASE_TIMEOUT} steps")
        elif self.steps > MAX_STEPS and not self.going_home:
            self.abandon(f"the behaviour ran past {MAX_STEPS} steps")
        return a


# -- episodes -------------------------------------------------------------------------------------
def motion_recording_config(camera, control_hz: int, physics_hz: int, ood: bool | None) -> dict:
    """A demonstration folder's configuration, marked as motion data: the two never share a folder."""
    return {**recording_config(camera, control_hz, physics_hz, ood), "kind": "motion",
            "motion_version": MOTION_VERSION}


def motion_scene(seed: int, ood: bool | None = None) -> Scene:
    """The seed's table (its own rng stream, so motion seed s is not demonstration seed s's layout)."""
    from ttlib.sim.tasks import is_ood_seed

    if ood is None:
        ood = is_ood_seed(seed)
    return sample_scene(np.random.default_rng([int(seed), MOTION_STREAM, 0]), ood=bool(ood),
                        seed=int(seed))


def simulation_problem(prev_blocks, obs) -> str | None:
    """Why the simulation cannot be trusted any more (non-finite, exploding, off the table), or None."""
    blocks, ee = np.asarray(obs["block_poses"], float), np.asarray(obs["ee_pose"], float)
    if not (np.all(np.isfinite(blocks)) and np.all(np.isfinite(ee))
            and np.isfinite(obs["finger_width"])):
        return "the simulation produced non-finite poses"
    if prev_blocks is not None:
        jump = float(np.max(np.linalg.norm(blocks[:, :3] - prev_blocks[:, :3], axis=1)))
        if jump > MAX_BLOCK_JUMP:
            return f"a block jumped {100 * jump:.0f} cm in one step (the simulation exploded)"
    half = np.asarray(TABLE_HALF_EXTENTS[:2])
    off = np.any(np.abs(blocks[:, :2] - np.asarray(TABLE_CENTRE[:2])) > half, axis=1) | (blocks[:, 2] < 0)
    if np.any(off):
        return f"block {int(np.argmax(off))} left the table"
    return None


def run_motion_episode(world: World, seed: int, ood: bool | None = None, behaviour: str | None = None,
                       render: bool = True, config_ood: bool | None = None) -> tuple[Episode, str | None]:
    """Play one seed's generic behaviour; returns the episode and None, or it and why to discard it.

    Packed like :func:`ttlib.sim.demo.run_expert_episode` (same arrays, every step filmed), with
    no prompts, no gesture, no goal and no success: ``task = {"kind": "motion", "behaviour": ...,
    "ended_early": reason or None}``. ``ood=None``: identical blocks iff the seed is an ood_test seed.
    """
    scene = motion_scene(seed, ood)
    world.reset(scene)
    script = MotionScript(scene, np.random.default_rng([int(seed), MOTION_STREAM, 1]), behaviour)
    film = StepFilm(render)
    failure, blocked, prev = None, 0, None
    while not script.done:
        obs = world.observation(render=render)
        failure = simulation_problem(prev, obs)
        if failure:
            break
        prev = obs["block_poses"]
        action = script.act(obs)
        film.add(obs, action)
        tracking = world.step(action)
        blocked = blocked + 1 if tracking > BLOCKED_ERROR else 0
        if blocked >= BLOCKED_STEPS:
            failure = f"the arm was blocked ({100 * tracking:.1f} cm off for {blocked} steps)"
            break
        if world.robot.ik_error > IK_TOLERANCE and not (script.done or script.going_home):
            script.abandon(f"IK could not reach a commanded pose ({100 * world.robot.ik_error:.1f} cm off)")
    failure = failure or script.failed
    if failure is None and (not film.ee or
                            np.linalg.norm(np.asarray(film.ee[-1][:3]) - HOME_POS) > HOME_TOL):
        failure = "the episode did not end at the home pose"
    cam = world.camera
    ep = Episode(
        **film.arrays(cam, len(scene.blocks)), prompt="", deictic_prompt="",
        task={"kind": "motion", "behaviour": script.behaviour, "ended_early": script.ended_early},
        scene=scene.to_dict(),
        gesture={"pick_frame": None, "place_frame": None, "pick_px": None, "place_px": None},
        camera=cam.to_dict(), seed=int(seed), ood=bool(scene.ood), success={}, goal=[],
        config=motion_recording_config(cam, world.control_hz, world.physics_hz, config_ood))
    return ep, failure
