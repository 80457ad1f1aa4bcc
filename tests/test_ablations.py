"""The gesture branch's ablations at one budget (ttlib.vdm.ablations) and their benchmark."""
import json
import shutil

import pytest

from ttlib import config
from ttlib.bench import ablations as bench
from ttlib.vdm import ablations
from ttlib.vdm.controlnet import BranchConfig
from ttlib.data.episodes import sample_episodes_dir


def test_each_variant_changes_one_thing_of_the_full_design():
    full = BranchConfig(**ablations.VARIANTS["full"]).to_dict()
    for name, change in ablations.VARIANTS.items():
        got = BranchConfig(**change).to_dict()    # a valid branch
        differs = {k for k in full if got[k] != full[k]}
        assert differs == set(change), name
    assert ablations.VARIANTS["auto_labels"] == {}   # the same branch; only its labels differ
    assert ablations.VARIANTS["full_seed1"] == {} and ablations.SEEDS == {"full_seed1": 1}


def test_every_profile_has_one_reduced_budget_with_the_tuned_unet_and_the_pointer():
    for profile in ("ci", "laptop", "gpu"):
        s = ablations.reduced_settings(profile)
        assert s["steps"] > 0 and s["tune_unet"] and s["pointer"]


def _runs_with_train(tmp_path, monkeypatch):
    """runs/data/train holding the shipped sample episodes."""
    (tmp_path / "data").mkdir()
    shutil.copytree(sample_episodes_dir(), tmp_path / "data" / "train")
    monkeypatch.setattr(config, "RUNS", tmp_path)


def test_the_auto_label_variant_trains_on_automatic_points_near_the_recorded_ones(tmp_path, monkeypatch):
    _runs_with_train(tmp_path, monkeypatch)
    recorded, none = ablations.training_episodes("full", "laptop")
    auto, labels = ablations.training_episodes("auto_labels", "laptop")
    assert none is None and labels["episodes"] == len(recorded) > 0
    assert labels["kept"] == len(auto) == len(recorded) - len(labels["rejected"])
    by_seed = {ep.seed: ep for ep in recorded}
    moved = 0
    for ep in auto:
        for key in ("pick_px", "place_px"):
            d = sum((a - b) ** 2 for a, b in zip(ep.gesture[key], by_seed[ep.seed].gesture[key])) ** 0.5
            assert d < 3.0               # the labeler's error, measured by bench labeling
            moved += d > 0
    assert moved > 0                     # the automatic points, not the recorded ones


def test_missing_training_data_names_the_stage(tmp_path, monkeypatch):
    monkeypatch.setattr(config, "RUNS", tmp_path)
    with pytest.raises(FileNotFoundError, match="record_train"):
        ablations.training_episodes("full", "laptop")


def test_train_variant_passes_its_one_change_and_the_shared_budget(tmp_path, monkeypatch):
    _runs_with_train(tmp_path, monkeypatch)
    import ttlib.vdm.gesture_training as gt

    seen = {}
    monkeypatch.setattr(gt, "train_gesture_branch", lambda *a, **kw: seen.update(kw) or "result")
    assert ablations.train_variant("naive", profile_name="laptop") == "result"
    assert seen["branch"] == {"inputs": "gesture"}
    assert seen["steps"] == ablations.reduced_settings("laptop")["steps"]
    assert seen["run_dir"] == tmp_path / "ablations" / "naive" and seen["seed"] == 0
    ablations.train_variant("full_seed1", profile_name="laptop")
    assert seen["seed"] == 1 and seen["branch"] == {}
    with pytest.raises(ValueError, match="unknown variant"):
        ablations.train_variant("no_such")


def test_bench_says_which_stage_trains_a_missing_variant(tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(config, "RUNS", tmp_path)
    with pytest.raises(FileNotFoundError, match="train_gesture_ablations"):
        bench.checkpoint_of("naive")
    assert bench.main(["--variants", "naive", "--episodes", "1"]) == 2
    assert bench.main(["--variants", "nope", "--episodes", "1"]) == 2
    assert "unknown variants" in capsys.readouterr().err


def test_results_of_the_same_scenes_fill_one_table():
    def res(names, seeds=(1, 2)):
        return {"variants": {n: {"x": n} for n in names}, "verdicts": {n: {} for n in names},
                "in_distribution_seeds": list(seeds), "ood_seeds": [3], "sampler_steps": 25}

    merged = bench.merge(res(["full", "naive"]), res(["naive", "auto_labels"]))
    assert set(merged["variants"]) == {"full", "naive", "auto_labels"}
    assert set(bench.merge(res(["full"], seeds=(7,)), res(["naive"]))["variants"]) == {"naive"}
    assert bench.merge(None, res(["naive"]))["variants"] == {"naive": {"x": "naive"}}


def test_report_prints_a_row_per_variant():
    cell = {"in_distribution": {"deictic": 0.75}, "ood": {"deictic": 0.5}, "psnr": 20.0, "ssim": 0.8, "fd": None}
    text = bench.report({"variants": {"full": cell}, "episodes": 4, "ood_episodes": 4, "sampler_steps": 25})
    assert "full" in text and "0.75" in text and "0.50" in text
