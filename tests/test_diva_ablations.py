"""The DiVA ablations (ttlib.policy.ablations): one budget, one change per variant, trained for real."""
import pytest
import torch

from ttlib import config
from ttlib.policy import ablations


@pytest.mark.parametrize("profile", ["ci", "laptop", "gpu"])
def test_every_variant_shares_the_budget_and_changes_one_thing(profile):
    legs, noises = {}, {}
    for v in ablations.VARIANTS:
        legs[v], noises[v] = ablations.variant_legs(v, profile)
    assert {v: {leg["model"]["num_goals"] for leg in ls} for v, ls in legs.items()} == {
        "n1": {1}, "n2": {2}, "n4": {4}, "n8": {8}, "n8_no_noise": {8}}
    assert noises == {"n1": False, "n2": True, "n4": True, "n8": True, "n8_no_noise": False}

    def rest(leg):   # everything but the goal count: the same for every variant
        return {**leg, "model": {k: v for k, v in leg["model"].items() if k != "num_goals"}}

    budget = ablations.budget_legs(profile)
    for ls in legs.values():
        assert len(ls) == len(budget)
        assert [rest(leg) for leg in ls] == [{**b, "model": b.get("model", {})} for b in budget]


def test_the_laptop_budget_is_the_shipped_divas_recipe():
    policy = config.profile_dict("laptop")["policy"]
    budget = ablations.budget_legs("laptop")
    assert len(budget) == len(policy["scratch"]) == 3
    for leg, ours in zip(policy["scratch"], budget):
        assert {k: v for k, v in ours.items() if k != "ckpt_every"} == {k: v for k, v in leg.items()
                                                                         if k != "ckpt_every"}
    assert sum(leg["steps"] for leg in budget) == 8500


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
        assert res.checkpoint == ablations.checkpoint(v, profile_name="ci")
        assert load_policy(res.checkpoint).config.num_goals == ablations.VARIANTS[v]["num_goals"]
    assert seen == {1: False, 4: True}
    # a run stopped part way is refused: it would be measured against finished ones
    ckpt = torch.load(res.checkpoint, weights_only=True)
    ckpt["step"] = 1
    torch.save(ckpt, res.checkpoint)
    with pytest.raises(FileNotFoundError, match="step 1 of 4"):
        ablations.checkpoint("n4", profile_name="ci")


def test_a_budget_of_legs_chains_them(tmp_path, monkeypatch):
    """A two-leg budget (as the laptop's three): the second leg starts from the first one's
    weights, the variant's checkpoint is the last leg's, and its wall time the legs' sum."""
    from ttlib.data.episodes import sample_episodes_dir
    from ttlib.policy import training

    torch.set_num_threads(1)
    monkeypatch.setattr(config, "RUNS", tmp_path)
    (tmp_path / "data").mkdir()
    (tmp_path / "data" / "train").symlink_to(sample_episodes_dir(), target_is_directory=True)
    real_profile = config.profile_dict

    def two_legs(name=None):
        d = real_profile(name)
        leg = dict(d["policy"]["ablation"])
        d["policy"]["ablation"] = ({**leg, "steps": 2, "ckpt_every": 1}, {**leg, "steps": 3, "ckpt_every": 1})
        return d

    monkeypatch.setattr(config, "profile_dict", two_legs)
    inits, walls = [], []
    real_phase = training.train_phase

    def spy(kind, spec, run_dir, init=None, **kw):
        inits.append(init)
        res = real_phase(kind, spec, run_dir, init, **kw)
        walls.append(res.wall_time_s)
        return res

    monkeypatch.setattr(training, "train_phase", spy)
    with pytest.raises(FileNotFoundError, match="2 leg"):
        ablations.checkpoint("n2", profile_name="ci")
    res = ablations.train_variant("n2", profile_name="ci", progress=False)
    assert inits == [None, ablations.leg_dir("n2", 0) / "checkpoint.pt"]
    assert res.checkpoint == ablations.leg_dir("n2", 1) / "checkpoint.pt" == ablations.checkpoint("n2", "ci")
    assert res.wall_time_s == pytest.approx(sum(walls))
    assert torch.load(res.checkpoint, weights_only=True)["step"] == 3
