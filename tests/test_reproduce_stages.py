"""The reproduce pipeline's order: every folder a DiVA phase trains on is recorded before it."""
import json
from pathlib import Path

import pytest

from ttlib import config, reproduce


@pytest.mark.parametrize("profile", ["ci", "laptop", "gpu"])
def test_every_diva_phase_folder_is_recorded_first(profile):
    policy = config.profile_dict(profile)["policy"]
    order = reproduce.default_stages(config.profile_dict(profile))
    scratch = policy.get("scratch", ())    # the scratch legs replace phases 3-5 where a profile has them
    specs = ([scratch] if isinstance(scratch, dict) else list(scratch)) or [
        policy.get(p) or {} for p in ("recover", "more", "extra")]
    for spec in specs:
        for folder in spec.get("data", ()):
            stage = f"record_{folder}"
            assert stage in reproduce.STAGES, stage
            assert order.index(stage) < order.index("train_diva"), stage


def test_the_default_run_records_only_the_folders_its_training_reads():
    laptop = config.profile_dict("laptop")
    assert "perturbed_turn" in reproduce.folders_read(laptop)          # DiVA's scratch legs read it
    assert "train_second" in reproduce.folders_read(laptop)            # the video model's locator legs
    dropped = [s for s in reproduce.DEFAULT_STAGES if s not in reproduce.default_stages(laptop)]
    # the scratch recipe replaces phases 3-5, so their perturbed folders are never read (the
    # video model's legs read train_extra and train_more_second, train_wide, train_wide_second and
    # train_vast, the twin tasks and the demonstrations of their unpaired scenes)
    assert dropped == ["record_perturbed_more", "record_perturbed_extra"]
    assert {"train_more", "train_extra", "train_more_second", "train_wide", "train_wide_second",
            "train_vast", "train_twin", "train_twin_pair", "train_twin_second",
            "train_twin_second_pair"} <= reproduce.folders_read(laptop)
    # without scratch legs (and the DiVA ablations, whose budget is the first leg's), phases 3-5
    # read them again
    phases = {**laptop, "policy": {k: v for k, v in laptop["policy"].items()
                                   if k not in ("scratch", "ablation")}}
    assert [s for s in reproduce.DEFAULT_STAGES if s not in reproduce.default_stages(phases)] == [
        "record_perturbed_turn"]                  # read by the scratch legs and the ablations alone
    assert {"perturbed_more", "train_extra", "perturbed_extra"} <= reproduce.folders_read(phases)
    ci = config.profile_dict("ci")    # no DiVA phases and no locator legs: train and motion alone
    assert reproduce.folders_read(ci) == {"train", "motion"}
    assert all(not s.startswith("record_") or s in ("record_train", "record_motion")
               for s in reproduce.default_stages(ci))


@pytest.mark.parametrize("stage, earlier, seeds, match", [
    ("stage_record_train_more", "train", [100, 612], "train already holds seeds up to 612"),
    ("stage_record_train_extra", "train_more", [500, 2003], "train_more already holds seeds up to 2003"),
    ("stage_record_train_wide", "train_extra", [2000, 4001], "train_extra already holds seeds up to 4001"),
    ("stage_record_train_vast", "train_wide", [4000, 8000], "train_wide already holds seeds up to 8000"),
    ("stage_record_train_twin_second", "train_twin", [108, 5315], "train_twin already holds seeds up to 5315"),
])
def test_a_record_stage_refuses_seeds_the_folder_before_it_holds(tmp_path, monkeypatch, stage, earlier,
                                                                 seeds, match):
    monkeypatch.setattr(config, "RUNS", tmp_path)
    (tmp_path / "data" / earlier).mkdir(parents=True)
    (tmp_path / "data" / earlier / "manifest.json").write_text(
        json.dumps({"episodes": [{"seed": s} for s in seeds]}))
    with pytest.raises(RuntimeError, match=match):
        getattr(reproduce, stage)(None)


def test_a_scratch_phase_replaces_the_five_and_passes_its_model_settings(tmp_path, monkeypatch):
    """With policy.scratch in the profile, train_diva trains that one phase from scratch on its folders,
    with its model settings (the action frame, the grasp-yaw head) and its training settings."""
    import types

    from ttlib.policy import training

    spec = {"steps": 7, "lr": 1e-3, "grasp_yaw_weight": 1.0, "data": ("train", "perturbed_turn"),
            "model": {"action_frame": "start", "grasp_yaw_head": True}}
    monkeypatch.setattr(config, "RUNS", tmp_path)
    monkeypatch.setattr(config, "profile_dict", lambda name=None: {"policy": {"scratch": spec, "finetune": {"x": 1}}})
    calls = []

    def fake_train(kind, folders, run_dir=None, init=None, phase=None, **model):
        folders = folders if isinstance(folders, list) else [folders]   # phase 1: runs/data/train alone
        calls.append(dict(kind=kind, folders=[p.name for p in folders], init=init, phase=phase, model=model))
        return types.SimpleNamespace(checkpoint=tmp_path / "ck.pt", wall_time_s=3.0, losses=[0.5, 0.25])

    monkeypatch.setattr(training, "train_policy", fake_train)
    monkeypatch.setattr(reproduce, "_ship", lambda ckpt, name, metrics, half=True: (name, metrics))
    with pytest.raises(FileNotFoundError, match="record_train"):
        reproduce.STAGES["train_diva"](None)          # its folders must be recorded first
    for d in spec["data"]:
        (tmp_path / "data" / d).mkdir(parents=True)
    out = reproduce.STAGES["train_diva"](None)
    assert len(calls) == 1 and calls[0]["init"] is None       # one leg given as a dict
    assert calls[0]["folders"] == ["train", "perturbed_turn"]
    assert calls[0]["model"] == spec["model"]
    assert calls[0]["phase"] == {"steps": 7, "lr": 1e-3, "grasp_yaw_weight": 1.0}
    assert out["checkpoint"] == ("diva", {"final_loss_mean_100": 0.375, "train_wall_time_s": 3.0})

    # legs: each from the last one's weights
    calls.clear()
    monkeypatch.setattr(config, "profile_dict", lambda name=None: {"policy": {"scratch": (spec, {**spec, "steps": 3})}})
    reproduce.STAGES["train_diva"](None)
    assert [c["init"] for c in calls] == [None, tmp_path / "ck.pt"] and calls[1]["phase"]["steps"] == 3

    # an ACT baseline trains on DiVA's legs only where the profile's act_recipe names them
    for recipe, legs in ((None, 1), ("scratch", 2)):
        calls.clear()
        policy = {"scratch": (spec, {**spec, "steps": 3}), "act_recipe": recipe}
        monkeypatch.setattr(config, "profile_dict", lambda name=None, policy=policy: {"policy": policy})
        out = reproduce.STAGES["train_act_vlg"](None)
        assert len(calls) == legs and {c["kind"] for c in calls} == {"act_vlg"}
        assert out["checkpoint"][0] == "act_vlg"
        if recipe:
            assert calls[0]["model"] == spec["model"] and calls[0]["folders"] == ["train", "perturbed_turn"]


def test_the_laptop_act_baselines_train_with_divas_recipe():
    p = config.profile_dict("laptop")["policy"]
    assert p["act_recipe"] == "scratch" and p["scratch"]


@pytest.mark.parametrize("profile", ["ci", "laptop", "gpu"])
def test_every_video_locator_folder_is_recorded_first(profile):
    order = reproduce.default_stages(config.profile_dict(profile))
    for leg in config.profile_dict(profile)["vdm"].get("stage1_locate") or ():
        for folder in leg["data"]:
            stage = f"record_{folder}"
            assert stage in reproduce.STAGES, stage
            assert order.index(stage) < order.index("train_vdm_VL"), stage


def test_the_video_locator_legs_follow_stage1_long(tmp_path, monkeypatch):
    """train_vdm_VL: stage 1, then stage1_long, then each locator leg from the last one's weights,
    on its folders, with the locator head and the leg's settings."""
    import types

    from ttlib.data import episodes as episodes_mod
    from ttlib.vdm import sampling, training

    leg = {"steps": 5, "locator_weight": 0.2, "locator_clips": 2, "data": ("train", "train_second"),
           "modes": ("VL",)}
    prof = {"vdm": {"stage1_long": {"steps": 4, "modes": ("VL",)},
                    "stage1_locate": (leg, {**leg, "steps": 3, "locator_diffuse": True})}}
    monkeypatch.setattr(config, "RUNS", tmp_path)
    monkeypatch.setattr(config, "profile_dict", lambda name=None: prof)
    monkeypatch.setattr(training, "load_autoencoder", lambda path: "ae")
    monkeypatch.setattr(sampling, "checkpoint_path", lambda name: tmp_path / f"{name}.pt")
    monkeypatch.setattr(episodes_mod, "load_folder", lambda folder, ood=None: [folder.name])
    monkeypatch.setattr(reproduce, "_ship", lambda ckpt, name, metrics, half=True: (name, metrics))
    calls = []

    def fake_stage(stage, episodes, ae, mode=None, init=None, run_dir=None, settings=None, unet=None, **kw):
        calls.append(dict(episodes=episodes, init=init, run=run_dir.name, settings=settings, unet=unet))
        return types.SimpleNamespace(checkpoint=run_dir / "checkpoint.pt", wall_time_s=2.0, losses=[0.5])

    monkeypatch.setattr(training, "train_video_stage", fake_stage)
    with pytest.raises(FileNotFoundError, match="record_train_second"):
        reproduce.STAGES["train_vdm_VL"](None)
    for d in leg["data"]:
        (tmp_path / "data" / d).mkdir(parents=True)
        (tmp_path / "data" / d / "manifest.json").write_text("{}")
    calls.clear()
    out = reproduce.STAGES["train_vdm_VL"](None)
    assert [c["run"] for c in calls] == ["vdm_VL", "vdm_VL_long", "vdm_VL_locate_0", "vdm_VL_locate_1"]
    assert calls[2]["init"] == tmp_path / "vdm" / "vdm_VL_long" / "checkpoint.pt"
    assert calls[3]["init"] == tmp_path / "vdm" / "vdm_VL_locate_0" / "checkpoint.pt"
    assert calls[2]["episodes"] == ["train", "train_second"] and calls[2]["unet"] == {"locator": True}
    assert calls[2]["settings"] == {"steps": 5, "locator_weight": 0.2, "locator_clips": 2}
    assert calls[3]["settings"]["locator_diffuse"] is True and calls[0]["unet"] is None
    assert out["wall_time_s"] == 8.0 and out["checkpoint"][0] == "vdm_VL"


@pytest.mark.parametrize("folder, seeds, counts", [
    ("train_more", "TRAIN_MORE_SEEDS", "TRAIN_MORE_EPISODES"),
    ("train_wide", "TRAIN_WIDE_SEEDS", "TRAIN_WIDE_EPISODES"),
])
def test_the_second_task_stage_records_the_folders_scenes_again(tmp_path, monkeypatch, folder, seeds, counts):
    """record_<folder>_second: a second task (kind second_task) on the folder's seeds, as many
    episodes as the folder holds, into its own folder."""
    from ttlib.sim import recorder

    monkeypatch.setattr(config, "RUNS", tmp_path)
    monkeypatch.setenv("TT_PROFILE", "laptop")
    calls = []
    monkeypatch.setattr(recorder, "main_record", lambda argv: calls.append(argv) or 0)
    out = reproduce.STAGES[f"record_{folder}_second"](type("A", (), {"workers": 2})())
    argv = dict(zip(calls[0][::2], calls[0][1::2]))
    assert argv["--kind"] == "second_task" and argv["--seeds"] == getattr(reproduce, seeds)
    assert argv["--episodes"] == str(getattr(reproduce, counts)["laptop"]) == str(out["episodes"])
    assert argv["--out"] == str(tmp_path / "data" / f"{folder}_second")
    monkeypatch.setattr(recorder, "main_record", lambda argv: 1)   # a failed recording stops the run
    with pytest.raises(RuntimeError, match=f"second tasks on {folder}"):
        reproduce.STAGES[f"record_{folder}_second"](type("A", (), {"workers": 2})())


def test_the_twin_stage_records_twin_tasks_on_the_training_seeds(tmp_path, monkeypatch):
    from ttlib.sim import recorder

    monkeypatch.setattr(config, "RUNS", tmp_path)
    monkeypatch.setenv("TT_PROFILE", "laptop")
    calls = []
    monkeypatch.setattr(recorder, "main_record", lambda argv: calls.append(argv) or 0)
    out = reproduce.STAGES["record_train_twin"](type("A", (), {"workers": 2})())
    argv = dict(zip(calls[0][::2], calls[0][1::2]))
    assert argv["--kind"] == "twin_task" and argv["--seeds"] == reproduce.TRAIN_TWIN_SEEDS
    assert argv["--episodes"] == "1000" == str(out["episodes"])
    assert argv["--out"] == str(tmp_path / "data" / "train_twin")
    lo, hi = (int(v) for v in reproduce.TRAIN_TWIN_SEEDS.split(":"))
    assert (lo, hi) == (int(reproduce.TRAIN_SEEDS.split(":")[0]), int(reproduce.TRAIN_VAST_SEEDS.split(":")[1]))


def _manifest(folder: Path, seeds):
    folder.mkdir(parents=True)
    (folder / "manifest.json").write_text(json.dumps({"episodes": [{"seed": s} for s in seeds]}))


def test_the_twin_pair_stage_records_the_demonstrations_of_the_unpaired_twin_scenes(tmp_path, monkeypatch):
    from ttlib.sim import recorder

    monkeypatch.setattr(config, "RUNS", tmp_path)
    with pytest.raises(RuntimeError, match="record_train_twin stage first"):
        reproduce.unpaired_twin_seeds()
    _manifest(tmp_path / "data" / "train_twin", [108, 130, 1017, 2005, 5314])
    _manifest(tmp_path / "data" / "train", [108, 109, 130])
    _manifest(tmp_path / "data" / "train_extra", [2005])
    _manifest(tmp_path / "data" / "train_second", [1017])   # a second task is not the scene's demonstration
    assert reproduce.unpaired_twin_seeds() == [1017, 5314]
    calls = []

    def fake_record(episodes, seeds, out, workers=1, **kw):
        calls.append((episodes, list(seeds), Path(out), workers, kw))
        return {"recorded": list(seeds)[:1], "kept": []}
    monkeypatch.setattr(recorder, "record", fake_record)
    out = reproduce.STAGES["record_train_twin_pair"](type("A", (), {"workers": 2})())
    assert calls == [(2, [1017, 5314], tmp_path / "data" / "train_twin_pair", 2, {})]   # kind demo
    assert out["seeds"] == 2 and out["episodes"] == 1
    _manifest(tmp_path / "data" / "train_wide", [1017, 5314])     # now every twin scene is paired
    assert reproduce.STAGES["record_train_twin_pair"](type("A", (), {"workers": 2})())["episodes"] == 0
    assert len(calls) == 1                                         # nothing more was recorded


def test_the_second_twin_pair_stage_pairs_against_the_folders_its_leg_reads(tmp_path, monkeypatch):
    """train_twin_second's pairs are checked against the demonstration folders the last locator leg
    reads, train_twin_pair among them and train_vast not: the folder then holds the same seeds on a
    machine with train_vast and one without."""
    from ttlib.sim import recorder

    monkeypatch.setattr(config, "RUNS", tmp_path)
    with pytest.raises(RuntimeError, match="record_train_twin_second stage first"):
        reproduce.unpaired_twin_seeds("train_twin_second", reproduce.TWIN_SECOND_PAIR_FOLDERS)
    _manifest(tmp_path / "data" / "train_twin_second", [5320, 6001, 9005])
    _manifest(tmp_path / "data" / "train_twin_pair", [5320])
    _manifest(tmp_path / "data" / "train_vast", [9005])       # not read by the leg: no pair
    calls = []

    def fake_record(episodes, seeds, out, workers=1, **kw):
        calls.append((episodes, list(seeds), Path(out)))
        return {"recorded": list(seeds), "kept": []}
    monkeypatch.setattr(recorder, "record", fake_record)
    out = reproduce.STAGES["record_train_twin_second_pair"](type("A", (), {"workers": 2})())
    assert calls == [(2, [6001, 9005], tmp_path / "data" / "train_twin_second_pair")]
    assert out["episodes"] == 2
    assert "train_vast" not in reproduce.TWIN_SECOND_PAIR_FOLDERS


def test_the_log_keeps_each_finished_stage_with_paths_from_the_repo_root(tmp_path, monkeypatch):
    """results/reproduce_log.json gains each stage's entry as it ends, so a run stopped
    by a later stage keeps the earlier ones, merged with what the file held; paths inside the repo
    are written from its root."""
    def first(args):
        return {"dir": str(config.REPO_ROOT / "runs" / "data" / "x"), "outside": "/elsewhere/y"}

    def second(args):
        raise RuntimeError("stopped")

    monkeypatch.setattr(reproduce, "RESULTS", tmp_path)
    monkeypatch.setitem(reproduce.STAGES, "fake_first", first)
    monkeypatch.setitem(reproduce.STAGES, "fake_second", second)
    (tmp_path / "reproduce_log.json").write_text(json.dumps({"older": {"wall_time_s": 1.0}}))
    with pytest.raises(RuntimeError, match="stopped"):
        reproduce.main(["--stages", "fake_first,fake_second"])
    log = json.loads((tmp_path / "reproduce_log.json").read_text())
    assert set(log) == {"older", "fake_first"}
    assert log["fake_first"]["dir"] == "runs/data/x" and log["fake_first"]["outside"] == "/elsewhere/y"
    assert log["fake_first"]["wall_time_s"] >= 0


def test_the_shipped_vl_was_trained_by_the_profiles_last_leg():
    # a leg shipped with tools/ship_vl_leg.py must also be the profile's last stage1_locate leg, or
    # `reproduce` would make another model than data_samples holds
    legs = config.profile_dict("laptop")["vdm"]["stage1_locate"]
    shipped = json.loads((config.DATA_SAMPLES / "checkpoints" / "vdm_VL" / "checkpoint.json").read_text())
    last, stored, train = legs[-1], shipped["config"], shipped["train_config"]
    assert len(shipped["metrics"]["locator_leg_wall_time_s"]) == len(legs)
    for key in ("locator_weight", "locator_clips", "motion_weight", "block_weight", "end_weight",
                "faint_oversample", "twin_oversample"):
        assert stored.get(key, 0.0) == last.get(key, 0.0), key
    for key in ("locator_diffuse", "block_weight_all", "block_contrast"):
        assert bool(stored.get(key, False)) == bool(last.get(key, False)), key
    for key in ("steps", "lr", "warmup_steps", "ema_decay", "schedule"):
        assert train[key] == last[key], key
    assert f"--data {','.join(last['data'])}" in " ".join(shipped["command"])


def test_paths_inside_the_repo_are_written_from_its_root():
    inside = config.REPO_ROOT / "data_samples" / "checkpoints" / "vdm_VL" / "checkpoint.pt"
    assert config.repo_relative(inside) == "data_samples/checkpoints/vdm_VL/checkpoint.pt"
    assert config.repo_relative(str(inside)) == "data_samples/checkpoints/vdm_VL/checkpoint.pt"
    assert config.repo_relative("/elsewhere/ck.pt") == "/elsewhere/ck.pt"
    assert config.repo_relative(3) == 3 and config.repo_relative(None) is None


def test_the_vg_stage_trains_its_own_recipe_without_the_locator(tmp_path, monkeypatch):
    """The V UNet has no locator head: V+G's phases ask for no locator loss; V+L+G's keep theirs."""
    import ttlib.vdm.controlnet as controlnet
    import ttlib.vdm.gesture_training as gt
    from ttlib.data.episodes import sample_episodes_dir
    import shutil

    (tmp_path / "data").mkdir()
    shutil.copytree(sample_episodes_dir(), tmp_path / "data" / "train")
    monkeypatch.setattr(config, "RUNS", tmp_path)
    monkeypatch.setenv("TT_PROFILE", "laptop")
    seen = []

    class Result:
        checkpoint, wall_time_s, losses = tmp_path / "ck.pt", 1.0, [0.5]

    monkeypatch.setattr(gt, "train_gesture_branch", lambda *a, **kw: seen.append((a[0], kw["settings"])) or Result)
    monkeypatch.setattr(controlnet, "export_branch", lambda src, dst: None)
    monkeypatch.setattr("ttlib.train.update_metrics", lambda *a, **kw: None)
    reproduce.STAGES["train_vdm_VG"](None)
    assert seen and all("vdm_V/" in str(base) for base, _ in seen)
    assert all(not s.get("locator_weight") and not s.get("track_weight") for _, s in seen)
    assert config.profile_dict("laptop")["vdm"]["gesture"]["phases"][-1]["locator_weight"] > 0
