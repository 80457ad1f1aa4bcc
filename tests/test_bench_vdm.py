"""`bench vdm` end to end on tiny, barely trained checkpoints: the JSON has the issue's shape."""
import json
import math

import numpy as np
import pytest
import torch

from ttlib import config
from ttlib.data.episodes import load_folder, sample_episodes_dir


def use_samples(monkeypatch, root):
    """The ci profile, with ``root`` standing in for data_samples and no model loaded yet."""
    from ttlib.vdm import sampling

    monkeypatch.setenv("TT_PROFILE", "ci")
    monkeypatch.setattr(config, "DATA_SAMPLES", root)
    monkeypatch.setattr(sampling, "_CACHE", {})


@pytest.fixture(scope="module")
def tiny_checkpoints(tmp_path_factory):
    """vdm_autoencoder, vdm_stage0, vdm_V, vdm_VL and vdm_features, trained for a few steps (ci sizes)."""
    from ttlib.reproduce import export_checkpoint
    from ttlib.vdm.features import train_course_feature_net
    from ttlib.vdm.training import train_autoencoder_on, train_video_stage

    root = tmp_path_factory.mktemp("samples")
    runs = tmp_path_factory.mktemp("runs")
    eps = load_folder(sample_episodes_dir(), ood=False, limit=4)
    torch.manual_seed(0)
    ae, r = train_autoencoder_on(eps, steps=3, run_dir=runs / "ae", progress=False, profile_name="ci")
    export_checkpoint(r.checkpoint, root / "checkpoints" / "vdm_autoencoder" / "checkpoint.pt")
    r0 = train_video_stage("stage0", eps, ae, run_dir=runs / "s0", steps=2, progress=False, profile_name="ci")
    export_checkpoint(r0.checkpoint, root / "checkpoints" / "vdm_stage0" / "checkpoint.pt")
    for mode in ("V", "VL"):
        r1 = train_video_stage("stage1", eps, ae, mode=mode, init=r0.checkpoint, run_dir=runs / mode,
                               steps=2, progress=False, profile_name="ci")
        export_checkpoint(r1.checkpoint, root / "checkpoints" / f"vdm_{mode}" / "checkpoint.pt")
    rf = train_course_feature_net(eps, run_dir=runs / "f", steps=2, profile_name="ci", progress=False)
    export_checkpoint(rf.checkpoint, root / "checkpoints" / "vdm_features" / "checkpoint.pt")
    return root


def test_bench_vdm_json(tiny_checkpoints, monkeypatch, tmp_path):
    from ttlib.bench import vdm

    use_samples(monkeypatch, tiny_checkpoints)
    out = tmp_path / "vdm.json"
    rc = vdm.main(["--episodes", "2", "--steps", "2", "--json", str(out), "--no-progress"])
    assert rc == 0
    res = json.loads(out.read_text())
    assert set(res["variants"]) == {"copy_first_frame", "stage0", "V", "VL"}
    for row in res["variants"].values():
        assert set(row) == {"psnr", "ssim", "fd", "ssim_still", "ssim_moving"}
        assert all(math.isfinite(v) for v in row.values())
    # a repeated first frame matches the real clip exactly on its first frame only: finite PSNR
    assert res["variants"]["copy_first_frame"]["psnr"] < 100
    assert res["judge"]["gt_aligned"] == 1.0 and res["judge"]["mismatched_aligned"] <= 0.05
    for name in ("stage0", "V", "VL"):
        for split in ("in_distribution", "ood"):
            a = res["alignment"][name][split]
            assert set(a) == {"regular", "deictic"} and all(0.0 <= v <= 1.0 for v in a.values())
    # models without a prompt report one figure under both keys
    assert res["alignment"]["V"]["ood"]["regular"] == res["alignment"]["V"]["ood"]["deictic"]
    assert res["autoencoder_psnr"] > 0 and res["seconds_per_plan"] > 0 and res["episodes"] == 2
    # V+L against copying scene by scene: the bench's own means, differenced, inside the interval
    d = res["VL_minus_copy"]["ssim"]
    want = res["variants"]["VL"]["ssim"] - res["variants"]["copy_first_frame"]["ssim"]
    assert d["difference"] == pytest.approx(want, abs=1e-6) and d["low"] <= d["difference"] <= d["high"]
    assert d["scenes"] == 2 and 0 <= d["scenes_ahead"] <= 2 and set(res["VL_minus_copy"]) == {"ssim", "psnr_db"}
    scenes = res["per_scene"]
    assert len(scenes["seeds"]) == 2 and set(scenes) == {"seeds", "copy_first_frame", "stage0", "V", "VL"}
    assert np.mean(scenes["VL"]["ssim"]) == pytest.approx(res["variants"]["VL"]["ssim"], abs=1e-6)
    # the twin split covers the same plans as the in-distribution regular rate
    from ttlib.eval.alignment import names_a_colour_twin
    from ttlib.bench.vdm import record_scenes

    twins = sum(names_a_colour_twin(e) for e in record_scenes(scenes["seeds"], False, progress=False)[0])
    for name in ("stage0", "V", "VL"):
        t, n = res["alignment_by_twin"][name]["twin"], res["alignment_by_twin"][name]["no_twin"]
        assert (t["plans"], n["plans"]) == (twins, 2 - twins)
        assert (t["aligned"] + n["aligned"]) / 2 == pytest.approx(res["alignment"][name]["in_distribution"]["regular"])


def test_bench_vdm_names_the_missing_stage(monkeypatch, tmp_path, capsys):
    from ttlib.bench import vdm
    from ttlib.vdm import sampling

    monkeypatch.setattr(config, "DATA_SAMPLES", tmp_path)
    monkeypatch.setattr(sampling, "_CACHE", {})
    assert vdm.main(["--episodes", "1"]) == 2
    assert "reproduce" in capsys.readouterr().err


def test_shipped_weights_are_half_and_load_back_as_float(tiny_checkpoints):
    from ttlib.vdm.training import load_video_model

    path = tiny_checkpoints / "checkpoints" / "vdm_VL" / "checkpoint.pt"
    state = torch.load(path, weights_only=False)["model"]
    big = [v for v in state.values() if v.is_floating_point() and v.numel() >= 1024]
    small = [v for v in state.values() if v.is_floating_point() and v.numel() < 1024]
    assert big and all(v.dtype == torch.float16 for v in big)
    assert small and all(v.dtype == torch.float32 for v in small)
    model = load_video_model(path)
    assert all(p.dtype == torch.float32 for p in model.parameters())


@pytest.fixture(scope="module")
def tiny_gesture_checkpoints(tiny_checkpoints, tmp_path_factory):
    """The tiny checkpoints and a V+G and a V+L+G branch beside their shipped UNets (2 steps each)."""
    import shutil

    from ttlib.vdm.controlnet import export_branch
    from ttlib.vdm.gesture_training import train_gesture_branch
    from ttlib.vdm.training import load_autoencoder

    root = tmp_path_factory.mktemp("gesture_samples")
    shutil.copytree(tiny_checkpoints, root, dirs_exist_ok=True)
    runs = tmp_path_factory.mktemp("gesture_runs")
    eps = load_folder(sample_episodes_dir(), ood=False, limit=4)
    ae = load_autoencoder(root / "checkpoints" / "vdm_autoencoder" / "checkpoint.pt")
    for name, base in (("vdm_VG", "vdm_V"), ("vdm_VLG", "vdm_VL")):
        res = train_gesture_branch(root / "checkpoints" / base / "checkpoint.pt", eps, ae, run_dir=runs / name,
                                   steps=2, progress=False, profile_name="ci", cache_dir=None)
        export_branch(res.checkpoint, root / "checkpoints" / name / "checkpoint.pt")
    return root


def test_bench_align_json_has_the_tables_shape(tiny_gesture_checkpoints, monkeypatch, tmp_path):
    from ttlib.bench import align

    use_samples(monkeypatch, tiny_gesture_checkpoints)
    out = tmp_path / "align.json"
    assert align.main(["--episodes", "2", "--steps", "1", "--json", str(out), "--no-progress"]) == 0
    res = json.loads(out.read_text())
    assert set(res["rows"]) == {"stage0", "V", "VL", "VG", "VLG"}
    for name, row in res["rows"].items():
        for split in ("in_distribution", "ood"):
            cell = row[split]
            assert 0.0 <= cell["regular"] <= 1.0 and 0.0 <= cell["deictic"] <= 1.0
        per = row["in_distribution"]["per_task"]
        assert set(per) == {"near", "stack"} and per["near"]["scenes"] + per["stack"]["scenes"] == 2
        if name in ("stage0", "V", "VG"):   # no prompt: one figure under both keys
            assert row["ood"]["regular"] == row["ood"]["deictic"]
    assert res["judge"]["gt_aligned"] == 1.0
    assert set(res["counterfactual"]) == {"VG", "VLG"} and set(res["click_noise_3px"]) == {"VLG"}
    assert res["seconds_per_plan"]["VL"] > 0 and res["seconds_per_plan"]["VLG"] > 0
    assert res["episodes"] == 2 and res["ood_episodes"] == 2
    # the verdicts behind each rate
    v = res["verdicts"]["VLG"]["in_distribution"]
    assert np.mean(v["deictic"]) == pytest.approx(res["rows"]["VLG"]["in_distribution"]["deictic"])
    # one row measured again fills the same file: the other rows stay, in the table's order
    assert align.main(["--episodes", "2", "--steps", "1", "--rows", "VG", "--json", str(out), "--no-progress"]) == 0
    again = json.loads(out.read_text())
    assert list(again["rows"]) == list(res["rows"]) and again["rows"]["VL"] == res["rows"]["VL"]
    assert set(again["filled_from"]) == {"stage0", "V", "VL", "VLG"}
    assert again["seconds_per_plan"] == res["seconds_per_plan"] and set(again["counterfactual"]) == {"VG", "VLG"}
    # other scenes: a fresh table
    assert align.main(["--episodes", "1", "--steps", "1", "--rows", "VG", "--json", str(out), "--no-progress"]) == 0
    assert set(json.loads(out.read_text())["rows"]) == {"VG"}


def test_bench_vdm_fills_a_new_row_into_an_earlier_table(tiny_gesture_checkpoints, monkeypatch, tmp_path, capsys):
    from ttlib.bench import vdm

    use_samples(monkeypatch, tiny_gesture_checkpoints)
    out = tmp_path / "vdm.json"
    args = ["--episodes", "2", "--steps", "1", "--json", str(out), "--no-progress"]
    assert vdm.main(args + ["--rows", "stage0,VL,VLG"]) == 0
    first = json.loads(out.read_text())
    assert list(first["variants"]) == ["copy_first_frame", "stage0", "VL", "VLG"]
    # one row measured again fills the same file: the others stay, in the table's order
    assert vdm.main(args + ["--rows", "VG"]) == 0
    again = json.loads(out.read_text())
    assert list(again["variants"]) == ["copy_first_frame", "stage0", "VL", "VG", "VLG"]
    assert again["variants"]["VL"] == first["variants"]["VL"] and set(again["filled_from"]) == {"stage0", "VL", "VLG"}
    assert again["alignment"]["VLG"] == first["alignment"]["VLG"] and "VG" in again["alignment"]
    assert again["seconds_per_plan"] == first["seconds_per_plan"] > 0       # V+L's figures kept
    assert again["VL_minus_copy"] == first["VL_minus_copy"]
    assert set(again["per_scene"]) == {"seeds", "copy_first_frame", "stage0", "VL", "VG", "VLG"}
    # other scenes: a fresh table
    assert vdm.main(["--episodes", "1", "--steps", "1", "--rows", "VG", "--json", str(out), "--no-progress"]) == 0
    assert list(json.loads(out.read_text())["variants"]) == ["copy_first_frame", "VG"]
    assert vdm.main(["--episodes", "1", "--rows", "VL,XYZ"]) == 2
    assert "unknown rows" in capsys.readouterr().err


def test_bench_align_refuses_an_unknown_row_and_names_a_missing_stage(tiny_checkpoints, monkeypatch, capsys):
    from ttlib.bench import align

    use_samples(monkeypatch, tiny_checkpoints)
    assert align.main(["--episodes", "1", "--rows", "VL,XYZ"]) == 2
    assert "unknown rows" in capsys.readouterr().err
    assert align.main(["--episodes", "1", "--rows", "VLG"]) == 2          # not shipped in this folder
    assert "train_vdm_VLG" in capsys.readouterr().err


def test_jittered_clicks_stay_within_the_radius_and_the_frame():
    from ttlib.bench.align import jitter_point

    rng = np.random.default_rng(0)
    pts = [jitter_point((10.0, 20.0), 3.0, rng, (64, 96)) for _ in range(200)]
    d = [math.hypot(x - 10, y - 20) for x, y in pts]
    assert max(d) <= 3.0 + 1e-9 and max(d) > 2.0
    edge = [jitter_point((0.0, 63.0), 3.0, rng, (64, 96)) for _ in range(50)]
    assert all(0 <= x <= 95 and 0 <= y <= 63 for x, y in edge)


def test_bench_align_measures_a_row_from_a_checkpoint_of_ones_own(tiny_gesture_checkpoints, monkeypatch,
                                                                  tmp_path, capsys):
    from ttlib.bench import align

    use_samples(monkeypatch, tiny_gesture_checkpoints)
    own = tiny_gesture_checkpoints / "checkpoints" / "vdm_VLG" / "checkpoint.pt"
    out = tmp_path / "val.json"
    assert align.main(["--episodes", "1", "--steps", "1", "--rows", "VLG", "--checkpoint", f"VLG={own}",
                       "--json", str(out), "--no-progress"]) == 0
    res = json.loads(out.read_text())
    assert res["checkpoints"]["VLG"].endswith("checkpoint.pt") and set(res["rows"]) == {"VLG"}
    with pytest.raises(SystemExit):
        align.main(["--rows", "VLG", "--checkpoint", "XYZ=a.pt"])
    assert "ROW=PATH" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        align.main(["--rows", "VLG", "--checkpoint", f"VLG={tmp_path / 'none.pt'}"])
    assert "does not exist" in capsys.readouterr().err
    assert align.main(["--episodes", "1", "--rows", "VL", "--checkpoint", f"VLG={own}"]) == 2
    assert "not among --rows" in capsys.readouterr().err
