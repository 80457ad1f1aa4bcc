"""Generic motion (stage 0 of the video model): every behaviour runs and ends home, same seed same
bytes, pushes and drops move blocks, the recorder keeps motion and demonstrations apart."""
import json

import numpy as np
import pytest

from ttlib.data import episodes as E
from ttlib.sim import motion, recorder
from ttlib.sim.expert import HOME_POS
from ttlib.sim.world import World

HW = (16, 24)          # tiny frames: the physics is what is tested
SEED = 500000          # motion seeds come from the training range
HOME_TOL = 0.015


@pytest.fixture(scope="module")
def world():
    w = World(image_hw=HW)
    yield w
    w.close()


@pytest.fixture(scope="module")
def episodes(world):
    """One episode of each behaviour, forced, on the same seed's table."""
    return {b: motion.run_motion_episode(world, SEED, behaviour=b) for b in motion.BEHAVIOURS}


def _moved(ep) -> float:
    """The largest distance (m) any block ends from where it started, in the table plane."""
    bp = ep.block_poses
    return float(np.max(np.linalg.norm(bp[-1, :, :2] - bp[0, :, :2], axis=1)))


@pytest.mark.parametrize("behaviour", list(motion.BEHAVIOURS))
def test_each_behaviour_runs_and_ends_home(episodes, behaviour):
    ep, failure = episodes[behaviour]
    assert failure is None
    assert ep.task == {"kind": "motion", "behaviour": behaviour, "ended_early": None}
    assert 40 <= len(ep) <= 140
    ep.check()
    assert ep.frames.shape[1:] == (*HW, 3) and ep.frames.shape[0] == len(ep)
    assert np.linalg.norm(ep.ee_pose[-1, :3] - np.asarray(HOME_POS)) < HOME_TOL
    assert ep.prompt == "" and ep.deictic_prompt == "" and ep.goal == [] and ep.success == {}
    assert set(ep.gesture.values()) == {None}
    assert ep.config["kind"] == "motion" and ep.config["image_hw"] == list(HW)


def test_pushes_and_drops_move_a_block_and_wandering_does_not(episodes):
    for b in ("push", "drop", "pick_place"):
        assert _moved(episodes[b][0]) > 0.03, b
    assert _moved(episodes["wander"][0]) < 0.005
    drop = episodes["drop"][0]
    assert np.max(drop.block_poses[:, :, 2]) > 0.08         # it was carried up before falling


def test_same_seed_same_bytes(episodes):
    with World(image_hw=HW) as other:                         # a fresh simulator
        again, _ = motion.run_motion_episode(other, SEED, behaviour="drop")
    assert E.episode_bytes(again) == E.episode_bytes(episodes["drop"][0])


def test_the_seed_draws_the_behaviour_with_the_documented_shares():
    rng = np.random.default_rng(0)
    draws = [motion.choose_behaviour(rng) for _ in range(4000)]
    for name, share in motion.BEHAVIOURS.items():
        assert abs(draws.count(name) / len(draws) - share) < 0.03


def test_a_behaviour_cut_short_still_goes_home_and_is_kept(world, monkeypatch):
    monkeypatch.setattr(motion, "MAX_STEPS", 10)
    ep, failure = motion.run_motion_episode(world, SEED, behaviour="pick_place")
    assert failure is None and "ran past 10 steps" in ep.task["ended_early"]
    assert np.linalg.norm(ep.ee_pose[-1, :3] - np.asarray(HOME_POS)) < HOME_TOL


def test_a_broken_simulation_is_reported():
    obs = {"ee_pose": np.r_[HOME_POS, 1.0, 0, 0, 0], "finger_width": 0.08,
           "block_poses": np.tile([0.5, 0.0, 0.025, 0, 0, 0, 1.0], (4, 1))}
    assert motion.simulation_problem(None, obs) is None
    jumped = dict(obs, block_poses=obs["block_poses"] + [0.3, 0, 0, 0, 0, 0, 0])
    assert "exploded" in motion.simulation_problem(obs["block_poses"], jumped)
    fallen = dict(obs, block_poses=obs["block_poses"] - [0, 0, 0.1, 0, 0, 0, 0])
    assert "left the table" in motion.simulation_problem(None, fallen)
    assert "non-finite" in motion.simulation_problem(None, dict(obs, finger_width=np.nan))


def test_recorder_refuses_motion_in_a_folder_of_demonstrations(tmp_path):
    recorder.record(1, range(0, 10), tmp_path, image_hw=HW, progress=False)
    with pytest.raises(ValueError, match="demo episodes"):
        recorder.record(1, range(SEED, SEED + 5), tmp_path, image_hw=HW, kind="motion",
                        progress=False)
    args = ["--kind", "motion", "--episodes", "1", "--seeds", f"{SEED}:{SEED + 5}", "--out",
            str(tmp_path), "--image-hw", "16x24"]
    assert recorder.main_record(args) == 2
    (tmp_path / E.MANIFEST).unlink()                           # a demo folder that lost its manifest
    with pytest.raises(ValueError, match="another configuration"):
        recorder.record(1, range(SEED, SEED + 5), tmp_path, image_hw=HW, kind="motion",
                        progress=False)
    assert [p.name for p in tmp_path.glob("episode_*.npz")] == [E.episode_filename(0)]
    with pytest.raises(ValueError, match="--kind"):
        recorder.record(1, range(0, 5), tmp_path, kind="dance", progress=False)


def test_cli_records_motion_that_the_loader_reads(tmp_path, capsys):
    args = ["--kind", "motion", "--episodes", "2", "--seeds", f"{SEED}:{SEED + 10}", "--out",
            str(tmp_path), "--image-hw", "16x24"]
    assert recorder.main_record(args) == 0
    manifest = json.loads((tmp_path / E.MANIFEST).read_text())
    assert manifest["config"] == recorder.default_config(HW, kind="motion")
    assert [e["seed"] for e in manifest["episodes"]] == [SEED, SEED + 1]
    eps = E.load_folder(tmp_path, verify=True)
    assert [e.task["kind"] for e in eps] == ["motion", "motion"]
    assert all(e.task["behaviour"] in motion.BEHAVIOURS for e in eps)
    assert len(E.load_folder(tmp_path, ood=False)) == 2 and E.load_folder(tmp_path, ood=True) == []
    assert recorder.main_record(args) == 0                    # resumed: both kept
    assert "0 recorded, 2 kept" in capsys.readouterr().out
