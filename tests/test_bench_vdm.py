"""`bench vdm` end to end on tiny, barely trained checkpoints: the JSON has the issue's shape."""
import json
import math

import numpy as np
import pytest
import torch

from ttlib import config
from ttlib.data.episodes import load_folder, sample_episodes_dir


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
    from ttlib.vdm import sampling

    monkeypatch.setenv("TT_PROFILE", "ci")
    monkeypatch.setattr(config, "DATA_SAMPLES", tiny_checkpoints)
    monkeypatch.setattr(sampling, "_CACHE", {})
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
