"""Perturbed demonstrations: the expert's own labels from states a little off its path (DART).

Behaviour cloning learns from states the expert visits. A trained policy is never exact: DiVA
executes each 10-action chunk open loop, and a small bias in its chunk leaves the arm ~1 cm from any
demonstrated state after one chunk. From there it has never seen what to do, errs more, and drifts
(notes/LOG.md: the first chunk ends 10 mm off the demo, the second closes the gripper
in mid-air). Laskey et al. (2017, "DART") fix this at the source: *execute* the expert's action
plus noise, but *record* the expert's clean action. The scripted expert acts in closed loop, so its
label at a perturbed state is the correction back towards its plan: exactly the data a policy needs
to recover from its own errors.

The noise here imitates a chunked policy's error: a drift held for ``hold`` steps (one chunk) plus
a little per-step jitter, on the translation only. The gripper command and the steps where the
fingers close or open are never perturbed (a push while grasping would knock the block away), and
an episode is kept only if the expert still succeeds, as for clean demonstrations.

    noise = ActionNoise(seed)
    executed = noise.perturb(action, expert.phase)     # the world gets this; the episode records `action`

**The delayed turn** (``turn_delay_max > 0``; the ``perturbed_turn`` recordings). The
expert turns the gripper to a cube's yaw in the first ~3 steps of its approach, so only a few
percent of the clean samples hold a turn, and DiVA learned never to turn: it grasped every cube at yaw 0 and
failed most on cubes turned by 30-45 degrees. Here the executed turn is held at 0 for the first d
steps of the approach (d drawn per episode, uniform in 0..turn_delay_max) while the expert's own
turn is recorded: it arrives over the cube unturned, the state DiVA ends up in, and goes on asking
for the turn at every step until the delay ends. That puts the turn label on the very states the
policy visits (DART's idea on the one action it never learned).
"""
from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

QUIET_PHASES = ("close", "release", "done")   # fingers moving, or finished: no perturbation
TURN_DELAY_MAX = 20     # steps, for the perturbed_turn recordings (the approach takes ~10-15)


@dataclass
class NoiseSettings:
    drift_std: float = 0.0015     # m per step, per axis, held for `hold` steps (~1.5 cm a chunk)
    step_std: float = 0.001       # m per step, per axis, fresh every step
    hold: int = 10                # steps a drift lasts: the policy's chunk length
    p_drift: float = 0.7          # chance that a hold period drifts at all
    turn_delay_max: int = 0       # steps: the approach's executed turn held at 0 for up to this many

    def to_dict(self) -> dict:
        d = asdict(self)
        if not d["turn_delay_max"]:   # as before the delayed turn: existing folders stay valid
            del d["turn_delay_max"]
        return d


class ActionNoise:
    """Random, seeded translation noise (and the delayed turn) for the executed action; see the
    module docstring."""

    def __init__(self, seed: int, settings: NoiseSettings | None = None):
        self.s = settings or NoiseSettings()
        if self.s.hold < 1 or min(self.s.drift_std, self.s.step_std, self.s.turn_delay_max) < 0:
            raise ValueError(f"bad noise settings {self.s}")
        self.rng = np.random.default_rng([int(seed), 9127])
        self.t, self.drift = 0, np.zeros(3)
        # its own stream, so the translation noise of a seed is the same with and without it
        self.turn_delay = (int(np.random.default_rng([int(seed), 9128]).integers(0, self.s.turn_delay_max + 1))
                           if self.s.turn_delay_max else 0)
        self.approach_steps = 0

    def perturb(self, action, phase: str) -> np.ndarray:
        """The action to execute: ``action`` with noise on its translation (not in QUIET_PHASES) and,
        with ``turn_delay_max``, its turn held at 0 for the approach's first ``turn_delay`` steps."""
        if self.t % self.s.hold == 0:
            on = self.rng.random() < self.s.p_drift
            self.drift = self.rng.normal(0.0, self.s.drift_std, 3) if on else np.zeros(3)
        self.t += 1
        jitter = self.rng.normal(0.0, self.s.step_std, 3)
        out = np.array(action, dtype=np.float32)
        if phase not in QUIET_PHASES:
            out[:3] += (self.drift + jitter).astype(np.float32)
        if phase == "approach":
            if self.approach_steps < self.turn_delay:
                out[5] = 0.0                   # the delayed turn: the hand does not turn yet
            self.approach_steps += 1
        return out
