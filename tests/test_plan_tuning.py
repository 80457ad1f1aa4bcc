"""ttlib.policy.plan_tuning: plans of the training scenes, and DiVA fine-tuned with them as goals."""
import numpy as np
import pytest

from ttlib import config
from ttlib.policy import plan_tuning

pytestmark = pytest.mark.usefixtures("one_torch_thread")


class FakePlanner:
    """A gesture planner that returns the first frame eight times, its pixel (0, 0) set to the seed."""

    name, gesture = "fake", True

    def __init__(self):
        self.calls = []

    def __call__(self, first_frame, prompt, gesture, seed=0):
        self.calls.append((prompt, gesture, seed))
        plan = np.repeat(np.asarray(first_frame, np.uint8)[None], 8, axis=0)
        plan[:, 0, 0, 0] = seed % 256
        return plan


@pytest.fixture(scope="module")
def episodes():
    from ttlib.data.episodes import load_folder, sample_episodes_dir

    return load_folder(sample_episodes_dir(), limit=3, ood=False)


def test_training_plans_use_each_episode_s_prompt_gesture_and_seed(episodes):
    planner = FakePlanner()
    plans = plan_tuning.training_plans(episodes, planner, progress=False)
    assert sorted(plans) == sorted((int(e.seed), e.deictic_prompt) for e in episodes)
    for (prompt, gesture, seed), ep in zip(planner.calls, episodes):
        assert prompt == ep.deictic_prompt and seed == ep.seed
        assert np.allclose(gesture[0], ep.gesture["pick_px"]) and np.allclose(gesture[1], ep.gesture["place_px"])
        assert plans[(seed, prompt)].shape == (8, *ep.frames.shape[1:])


def test_training_plans_refuse_held_out_scenes_and_a_planner_without_gestures(episodes):
    import dataclasses

    held_out = dataclasses.replace(episodes[0], seed=config.seed_range("val")[0])
    with pytest.raises(ValueError, match="training scenes only"):
        plan_tuning.training_plans([held_out], FakePlanner(), progress=False)
    words_only = FakePlanner()
    words_only.gesture = False
    with pytest.raises(ValueError, match="no gesture branch"):
        plan_tuning.training_plans(episodes, words_only, progress=False)


def test_the_fine_tune_starts_from_init_and_records_its_plans(tmp_path, monkeypatch, episodes):
    from ttlib.data.episodes import load_folder, sample_episodes_dir
    from ttlib.policy.training import train_policy
    from ttlib.train import load_checkpoint

    init = train_policy("diva", sample_episodes_dir(), steps=1, limit=3, profile_name="ci",
                        run_dir=tmp_path / "init", progress=False).checkpoint
    monkeypatch.setattr(config, "RUNS", tmp_path)
    with pytest.raises(FileNotFoundError, match="record_train"):
        plan_tuning.train_plan_tuned(init, "ci", planner=FakePlanner(), progress=False)
    (tmp_path / "data").mkdir()
    (tmp_path / "data" / "train").symlink_to(sample_episodes_dir())
    res = plan_tuning.train_plan_tuned(init, "ci", planner=FakePlanner(), progress=False)
    assert res.checkpoint == plan_tuning.run_dir() / "checkpoint.pt"
    saved = load_checkpoint(res.checkpoint)["config"]
    every = load_folder(sample_episodes_dir(), ood=False)       # the ci recipe trains on all of them
    assert saved["episodes_with_plans"] == len(every) and saved["plan_goal_p"] == 0.5
    assert saved["init"] == str(init)
