"""The DiVA ablations (ttlib.policy.ablations): one budget, one change per variant, trained for real."""
import pytest
import torch

from ttlib import config
from ttlib.policy import ablations


@pytest.mark.parametrize("profile", ["ci", "laptop", "gpu"])
def test_every_variant_shares_the_budget_and_changes_one_thing(profile):
    specs, noises = {}, {}
    for v in ablations.VARIANTS:
        specs[v], noises[v] = ablations.variant_spec(v, profile)
    assert {v: s["model"]["num_goals"] for v, s in specs.items()} == {"n1": 1, "n2": 2, "n4": 4, "n8": 8,
                                                                     "n8_no_noise": 8}
    assert noises == {"n1": False, "n2": True, "n4": True, "n8": True, "n8_no_noise": False}

    def rest(spec):   # everything but the goal count: the same for every variant
        return {**spec, "model": {k: v for k, v in spec["model"].items() if k != "num_goals"}}

    assert all(rest(s) == rest(specs["n8"]) for s in specs.values())
    assert rest(specs["n8"]) == {**ablations.ablation_settings(profile),
                                 "model": ablations.ablation_settings(profile).get("model", {})}


def test_the_laptop_budget_is_the_first_scratch_leg_for_fewer_steps():
    policy = config.profile_dict("laptop")["policy"]
    leg, budget = policy["scratch"][0], policy["ablation"]
    assert budget["steps"] < leg["steps"]
    for k in ("batch_size", "samples_per_plan", "start_samples", "lr", "schedule", "action_weights",
              "l2_weights", "grasp_yaw_weight", "data", "model"):
        assert budget[k] == leg[k], k


def test_studies_name_their_variants_and_bad_names_are_refused():
    assert ablations.study_variants("n-goals") == ("n1", "n2", "n4", "n8")
    assert ablations.study_variants("temporal-noise") == ("n8", "n8_no_noise")
    with pytest.raises(ValueError, match="n-goals"):
        ablations.study_variants("goals")
    with pytest.raises(ValueError, match="n8_no_noise"):
        ablations.run_dir("n16")


def test_a_missing_variant_or_folder_names_the_stage(tmp_path, monkeypatch):
    monkeypatch.setattr(config, "RUNS", tmp_path)
    with pytest.raises(FileNotFoundError, match="train_diva_ablations"):
        ablations.checkpoint("n2")
    with pytest.raises(FileNotFoundError, match="record_train"):
        ablations.train_variant("n2", profile_name="ci", progress=False)


def test_a_variant_trains_with_its_goal_count_and_noise(tmp_path, monkeypatch):
    """Two real ci-sized runs from the shipped sample episodes: the checkpoint holds the variant's
    N, and the no-noise variant's dataset always takes the same goal frames."""
    from ttlib.data.episodes import sample_episodes_dir
    from ttlib.policy import load_policy
    from ttlib.policy import training

    torch.set_num_threads(1)
    monkeypatch.setattr(config, "RUNS", tmp_path)
    (tmp_path / "data").mkdir()
    (tmp_path / "data" / "train").symlink_to(sample_episodes_dir(), target_is_directory=True)
    seen = {}
    real = training.dataset_for

    def spy(cfg, episodes, temporal_noise=True, limit=None):
        seen[cfg.num_goals] = temporal_noise
        return real(cfg, episodes, temporal_noise, limit)

    monkeypatch.setattr(training, "dataset_for", spy)
    for v in ("n1", "n4"):
        res = ablations.train_variant(v, profile_name="ci", progress=False)
        assert res.checkpoint == ablations.checkpoint(v)
        assert load_policy(res.checkpoint).config.num_goals == ablations.VARIANTS[v]["num_goals"]
    assert seen == {1: False, 4: True}
    # a run stopped part way is refused: it would be measured against finished ones
    ckpt = torch.load(res.checkpoint, weights_only=True)
    ckpt["step"] = 1
    torch.save(ckpt, res.checkpoint)
    with pytest.raises(FileNotFoundError, match="step 1 of 4"):
        ablations.checkpoint("n4")
