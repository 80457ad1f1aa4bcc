"""The reproduce pipeline's order: every folder a DiVA phase trains on is recorded before it."""
import json

import pytest

from ttlib import config, reproduce


@pytest.mark.parametrize("profile", ["ci", "laptop", "gpu"])
def test_every_diva_phase_folder_is_recorded_first(profile):
    policy = config.profile_dict(profile)["policy"]
    order = reproduce.DEFAULT_STAGES
    for phase in ("recover", "more", "extra"):
        for folder in policy.get(phase, {}).get("data", ()):
            stage = f"record_{folder}"
            assert stage in reproduce.STAGES, stage
            assert order.index(stage) < order.index("train_diva"), stage


def test_train_more_refuses_seeds_that_train_already_holds(tmp_path, monkeypatch):
    monkeypatch.setattr(config, "RUNS", tmp_path)
    (tmp_path / "data" / "train").mkdir(parents=True)
    (tmp_path / "data" / "train" / "manifest.json").write_text(
        json.dumps({"episodes": [{"seed": 100}, {"seed": 612}]}))
    with pytest.raises(RuntimeError, match="up to 612"):
        reproduce.stage_record_train_more(None)


def test_train_extra_refuses_seeds_that_train_more_already_holds(tmp_path, monkeypatch):
    monkeypatch.setattr(config, "RUNS", tmp_path)
    (tmp_path / "data" / "train_more").mkdir(parents=True)
    (tmp_path / "data" / "train_more" / "manifest.json").write_text(
        json.dumps({"episodes": [{"seed": 500}, {"seed": 2003}]}))
    with pytest.raises(RuntimeError, match="train_more already holds seeds up to 2003"):
        reproduce.stage_record_train_extra(None)

