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


@pytest.mark.parametrize("stage, earlier, seeds, match", [
    ("stage_record_train_more", "train", [100, 612], "train already holds seeds up to 612"),
    ("stage_record_train_extra", "train_more", [500, 2003], "train_more already holds seeds up to 2003"),
])
def test_a_record_stage_refuses_seeds_the_folder_before_it_holds(tmp_path, monkeypatch, stage, earlier,
                                                                 seeds, match):
    monkeypatch.setattr(config, "RUNS", tmp_path)
    (tmp_path / "data" / earlier).mkdir(parents=True)
    (tmp_path / "data" / earlier / "manifest.json").write_text(
        json.dumps({"episodes": [{"seed": s} for s in seeds]}))
    with pytest.raises(RuntimeError, match=match):
        getattr(reproduce, stage)(None)
