"""ttlib.eval.rollout: the closed-loop runner, its early stop, its failures, and a tiny DiVA in the loop."""
import numpy as np
import pytest
import torch

from ttlib import config
from ttlib.eval import rollout
from ttlib.eval.rollout import make_runner, rollout_episode, run_rollouts
from ttlib.sim import metrics

TEST_SEED = config.seed_range("test")[0]


pytestmark = pytest.mark.usefixtures("one_torch_thread")


@pytest.fixture(scope="module")
def world():
    w = rollout.make_world()
    yield w
    w.close()


@pytest.fixture(scope="module")
def expert_results():
    """The expert on one seed in and out of distribution, through two spawned workers."""
    return run_rollouts("expert", [TEST_SEED, TEST_SEED], ood=[False, True], workers=2, progress=False)


def test_expert_succeeds_in_and_out_of_distribution(expert_results):
    assert [r["ood"] for r in expert_results] == [False, True]
    for r in expert_results:
        assert r["pick"] and r["place"] and r["success"], r
        assert r["seed"] == TEST_SEED and r["reason"].startswith("succeeded")
    assert "left" in expert_results[1]["prompt"] or "right" in expert_results[1]["prompt"] \
        or "front" in expert_results[1]["prompt"] or "back" in expert_results[1]["prompt"]


def test_episode_stops_five_steps_after_the_first_success(expert_results):
    from ttlib.sim.tasks import goal_position, sample_episode_spec

    for r in expert_results:
        scene, task = sample_episode_spec(r["seed"], r["ood"])
        goal = goal_position(scene, task)
        traj, s = r["trajectory"], r["first_success"]
        assert len(traj) == r["steps"] + 1 and r["steps"] == s + rollout.STOP_AFTER_SUCCESS
        assert metrics.success(traj[: s + 1], goal, task.kind)["success"]
        assert not metrics.success(traj[:s], goal, task.kind)["success"]


class ConstantRunner:
    """Returns the same chunk every query: NaN to test failures, zeros to test the step cap."""

    name, demo, needs_frames = "constant", None, False

    def __init__(self, chunk):
        self.chunk, self.queries = np.asarray(chunk, np.float32), 0

    def reset(self, scene, task, first_frame, info):
        assert first_frame.shape == (info.camera.height, info.camera.width, 3)

    def act(self, obs):
        self.queries += 1
        return self.chunk


def test_a_non_finite_action_ends_the_episode_as_a_failure(world, caplog):
    chunk = np.zeros((10, 7), np.float32)
    chunk[3, 2] = np.nan
    res = rollout_episode(ConstantRunner(chunk), TEST_SEED, False, world=world)
    assert not res["success"] and res["steps"] == 0
    assert "non-finite" in res["reason"] and "rows [3]" in res["reason"]
    assert "non-finite" in caplog.text


def test_max_steps_cuts_a_chunk_short(world):
    runner = ConstantRunner(np.r_[np.zeros(6), 1.0][None].repeat(3, 0))
    res = rollout_episode(runner, TEST_SEED, False, max_steps=7, world=world)
    assert res["steps"] == 7 and runner.queries == 3 and not res["success"]
    assert res["reason"] == "no success within 7 steps" and len(res["trajectory"]) == 8


def test_a_wrong_chunk_shape_is_a_bug_not_a_failure(world):
    with pytest.raises(ValueError, match=r"\(k, 7\)"):
        rollout_episode(ConstantRunner(np.zeros((2, 6))), TEST_SEED, False, max_steps=3, world=world)


@pytest.fixture(scope="module")
def tiny_diva(tmp_path_factory):
    """An untrained DiVA of the ci profile's sizes, saved by train_policy (2 steps on 2 episodes)."""
    from ttlib.data.episodes import sample_episodes_dir
    from ttlib.policy import train_policy

    torch.set_num_threads(1)
    run_dir = tmp_path_factory.mktemp("diva")
    res = train_policy("diva", sample_episodes_dir(), steps=2, run_dir=run_dir, profile_name="ci",
                       limit=2, progress=False)
    return res.checkpoint


def test_tiny_diva_runs_through_the_loop_on_an_oracle_plan(tiny_diva, world, tmp_path):
    runner = make_runner("diva-oracle", tiny_diva)
    res = rollout_episode(runner, TEST_SEED, True, max_steps=12, record_video=True, world=world)
    assert res["steps"] == 12 and res["ood"] and res["demo_failure"] is None
    assert res["frames"].shape == (13, 64, 96, 3) and res["frames"].dtype == np.uint8
    assert runner.extra_inputs["goal_tokens"].shape[1] == runner.config.num_goals * runner.config.tokens
    paths = rollout.write_video(res["frames"], tmp_path / "ep", "both")
    assert [p[-4:] for p in paths] == [".gif", ".npy"]
    assert np.load(paths[1]).shape == (13, 64, 96, 3)


def test_diva_plan_takes_an_imagined_plan(tiny_diva, world):
    seen = {}

    def plan_fn(first_frame, prompt, gesture):
        seen.update(prompt=prompt, gesture=gesture)
        return np.repeat(first_frame[None], 5, axis=0)      # "nothing moves": a valid plan

    runner = make_runner("diva-plan", tiny_diva, plan_fn=plan_fn)
    res = rollout_episode(runner, TEST_SEED, False, max_steps=3, world=world)
    assert res["steps"] == 3 and seen["prompt"].endswith("this to there")
    assert len(seen["gesture"]["pick_px"]) == 2
    bad = make_runner("diva-plan", tiny_diva, plan_fn=lambda f, p, g: f)
    with pytest.raises(ValueError, match="plan_fn must return"):
        rollout_episode(bad, TEST_SEED, False, max_steps=3, world=world)


def test_a_runner_takes_the_yaw_control_its_profile_chose(tiny_diva, yaw_controls):
    assert make_runner("diva-oracle", tiny_diva).yaw_control == "chunk"       # the checkpoint's own
    yaw_controls({"diva": "head"})
    with pytest.raises(ValueError, match="grasp-yaw head"):                  # applied: this DiVA has none
        make_runner("diva-oracle", tiny_diva)
    yaw_controls({"diva": None})
    assert make_runner("diva-oracle", tiny_diva).yaw_control == "chunk"


def test_a_method_s_own_yaw_control_wins_and_an_explicit_one_overrides_both(tiny_diva, yaw_controls):
    yaw_controls({"diva": "head", "diva-oracle": "chunk"})
    assert rollout.chosen_yaw_control("diva-oracle", "diva") == "chunk"    # the method's entry first
    assert rollout.chosen_yaw_control("video-vlg", "diva") == "head"       # else the kind's
    assert rollout.chosen_yaw_control("act-v", "act_v") is None            # else the checkpoint's own
    assert make_runner("diva-oracle", tiny_diva).yaw_control == "chunk"
    with pytest.raises(ValueError, match="grasp-yaw head"):                  # the override is applied
        make_runner("diva-oracle", tiny_diva, yaw_control="head")
    with pytest.raises(ValueError, match="'head' or 'chunk'"):
        make_runner("diva-oracle", tiny_diva, yaw_control="expert")
    with pytest.raises(ValueError, match="no yaw control"):
        make_runner("expert", yaw_control="chunk")


def test_an_episode_records_the_yaw_control_it_ran_with(tiny_diva, world):
    res = rollout_episode(make_runner("diva-oracle", tiny_diva), TEST_SEED, False, max_steps=2, world=world)
    assert res["yaw_control"] == "chunk"


def test_bad_input_gets_clear_errors(tiny_diva, tmp_path):
    with pytest.raises(ValueError, match="unknown rollout method 'diva'"):
        make_runner("diva")
    with pytest.raises(FileNotFoundError, match="reproduce --stages train_act_v"):
        make_runner("act-v", tmp_path / "nothing.pt")
    with pytest.raises(FileNotFoundError, match="train_act_vl"):
        run_rollouts("act-vl", [TEST_SEED], checkpoint=tmp_path / "nothing.pt", progress=False)
    with pytest.raises(ValueError, match="holds a diva policy; method 'act-vlg' needs act_vlg"):
        make_runner("act-vlg", tiny_diva)
    with pytest.raises(ValueError, match="needs plan_fn"):
        make_runner("diva-plan", tiny_diva)
    with pytest.raises(ValueError, match="module-level"):
        run_rollouts("diva-plan", [1, 2], workers=2, checkpoint=tiny_diva,
                     plan_fn=lambda f, p, g: f, progress=False)
    with pytest.raises(ValueError, match="2 flags for 1 seeds"):
        run_rollouts("expert", [TEST_SEED], ood=[True, False], progress=False)


def test_the_video_rows_act_with_the_plan_tuned_diva_and_a_missing_one_names_its_stage(tmp_path):
    assert [rollout.checkpoint_name(m) for m in ("video-vl", "video-vg", "video-vlg")] == ["diva_plans"] * 3
    assert rollout.checkpoint_name("diva-oracle") == "diva" and rollout.checkpoint_name("avdc-like") == "diva"
    assert rollout.checkpoint_name("expert") is None
    with pytest.raises(FileNotFoundError, match="--stages train_diva_plans"):
        rollout.resolve_checkpoint("video-vlg", checkpoints_dir=tmp_path)
