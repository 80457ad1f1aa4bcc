"""ttlib.eval.failures: each failed episode gets the mode that explains it, checked on records and
on real rollouts (the expert succeeds; a gripper that never moves never reaches)."""
import numpy as np
import pytest

from ttlib import config
from ttlib.eval import rollout
from ttlib.eval.failures import MODES, REACH, failure_counts, failure_mode

TEST_SEED = config.seed_range("test")[0]


def record(**kw):
    base = {"success": False, "pick": False, "reason": "no success within 250 steps",
            "closest_approach_m": 0.005, "other_lift_m": 0.0}
    return {**base, **kw}


def test_each_mode_from_a_record():
    assert failure_mode(record(success=True, pick=True)) == "success"
    assert failure_mode(record(closest_approach_m=REACH + 0.01)) == "no reach"
    assert failure_mode(record()) == "no grasp"
    assert failure_mode(record(pick=True)) == "misplaced"
    assert failure_mode(record(pick=True, other_lift_m=0.08)) == "wrong block"
    assert failure_mode(record(reason="policy failed at step 3: non-finite action values")) == "policy error"


def test_counts_cover_every_mode_and_add_up():
    recs = [record(), record(), record(success=True, pick=True), record(pick=True)]
    c = failure_counts(recs)
    assert list(c) == list(MODES) and sum(c.values()) == len(recs)
    assert c["no grasp"] == 2 and c["success"] == 1 and c["misplaced"] == 1 and c["wrong block"] == 0


def test_a_record_without_the_fields_says_what_is_missing():
    with pytest.raises(KeyError, match="closest_approach_m"):
        failure_mode({"success": False, "pick": False, "reason": ""})


class StillRunner:
    """Holds the arm where it is: the gripper never reaches a block."""

    name, demo, needs_frames = "still", None, False

    def reset(self, scene, task, first_frame, info):
        pass

    def act(self, obs):
        return np.zeros((10, 7), np.float32)


@pytest.mark.usefixtures("one_torch_thread")
def test_real_rollouts_are_classified():
    world = rollout.make_world()
    try:
        still = rollout.rollout_episode(StillRunner(), TEST_SEED, False, max_steps=20, world=world)
        expert = rollout.rollout_episode(rollout.make_runner("expert"), TEST_SEED, False, world=world)
    finally:
        world.close()
    assert failure_mode(still) == "no reach" and still["closest_approach_m"] > REACH
    assert still["other_lift_m"] < 0.01
    assert failure_mode(expert) == "success" and expert["closest_approach_m"] < REACH
