"""tools/keyframe_timing.py: the expert's key frames, the setting restored, the paired summary."""
from types import SimpleNamespace

import numpy as np
import pytest

from _tools import load_tool

kt = load_tool("keyframe_timing")


def _episode(length, pick, place, seed=7):
    return SimpleNamespace(frames=np.zeros((length, 2, 2, 3), np.uint8), seed=seed,
                           gesture={"pick_frame": pick, "place_frame": place})


def test_expert_key_frames_are_the_clip_frames_nearest_grasp_and_release():
    # 70 steps -> clip indices 0, 10, 20, 30, 39, 49, 59, 69
    assert kt.expert_key_frames(_episode(70, 20, 50), 8) == [2, 5]
    assert kt.expert_key_frames(_episode(70, 9, 60), 8) == [1, 6]
    # never frame 0, and "this" before "there" even when both are nearest the same frame
    assert kt.expert_key_frames(_episode(70, 0, 1), 8) == [1, 2]


def test_expert_key_frames_refuse_an_episode_without_a_grasp():
    with pytest.raises(ValueError, match="no recorded grasp"):
        kt.expert_key_frames(_episode(70, None, 50), 8)


def test_key_frames_of_restores_the_model_setting_even_after_an_error():
    model = SimpleNamespace(settings={"gesture_branch": {"frames": [2, 5]}})
    with kt.key_frames_of(model, (1, 6)):
        assert model.settings["gesture_branch"]["frames"] == [1, 6]
    with pytest.raises(RuntimeError):
        with kt.key_frames_of(model, (3, 6)):
            raise RuntimeError("a plan failed")
    assert model.settings["gesture_branch"]["frames"] == [2, 5]


def test_summary_pairs_the_scenes():
    rows = [{"seed": s, "fixed_frames": [2, 5], "expert_frames": [2, 5] if s % 2 else [1, 5],
             "fixed": {"psnr": 20.0, "ssim": 0.80, "aligned": True},
             "expert": {"psnr": 20.0 + (0 if s % 2 else 0.5), "ssim": 0.80, "aligned": s != 4}}
            for s in range(6)]
    vl = {s: {"psnr": 20.25, "ssim": 0.81} for s in range(6)}
    s = kt.summary(rows, vl)
    assert s["scenes"] == 6 and s["other_frames"] == 3
    assert s["fixed"]["aligned"] == 6 and s["expert"]["aligned"] == 5
    assert s["expert_minus_fixed"]["psnr"]["difference"] == pytest.approx(0.25)
    assert s["expert_minus_fixed"]["psnr"]["scenes_ahead"] == 3
    assert s["expert_minus_VL"]["psnr"]["difference"] == pytest.approx(0.0)
    assert s["expert_minus_VL"]["ssim"]["difference"] == pytest.approx(-0.01)
    assert "3 with expert key frames other" in kt.report(s)
