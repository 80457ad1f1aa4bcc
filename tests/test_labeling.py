"""Automatic gesture labeling: key frames, the detector, tracking, filters, the benchmark's JSON."""
import copy
import json

import numpy as np
import pytest
import torch

from ttlib.data.episodes import load_folder, sample_episodes_dir
from ttlib.labeling import KeyFrameError, LabelFilters, auto_gesture, auto_labelled, key_frames, label_episode
from ttlib.labeling.classical import TemplateDetector, load_template_detector
from ttlib.labeling.detector import (Detection, DetectorTraining, GripperNet, default_detector,
                                     gripper_points, load_detector, shipped_detector_path,
                                     train_detector, training_frames)
from ttlib.labeling.evaluate import landing_truth, summarize
from ttlib.labeling.tracking import track_object


@pytest.fixture(scope="module")
def samples():
    return load_folder(sample_episodes_dir(), limit=3) + load_folder(sample_episodes_dir(), ood=True, limit=1)


# --- key frames ------------------------------------------------------------------------------------

@pytest.mark.parametrize("signal, close, open_", [
    ([1, 1, -1, -1, -1, 1, 1], 2, 5),
    ([-1, -1, 1, 1, -1, 1], 4, 5),               # starts closed: the first close comes after an open
    ([1.0, 0.3, -0.2, -1.0, -0.5, 0.4], 2, 5),   # a ramp: "closed" is below 0
    ([1, -1, 1, -1, 1], 1, 2),                   # the first grasp and its release, not a later one
])
def test_key_frames_of_synthetic_signals(signal, close, open_):
    kf = key_frames(np.array(signal, dtype=float))
    assert (kf.close, kf.open) == (close, open_)


@pytest.mark.parametrize("signal, words", [
    ([1, 1, 1], "never closes"),
    ([-1, -1, -1], "closed in every frame"),
    ([1, 1, -1, -1], "never opens again"),
    ([], "empty"),
    ([1, np.nan, -1, 1], "not finite"),
])
def test_key_frames_refuse_signals_without_a_grasp(signal, words):
    with pytest.raises(KeyFrameError, match=words):
        key_frames(np.array(signal, dtype=float))


def test_key_frames_refuse_the_actions_array():
    with pytest.raises(KeyFrameError, match="episode.gripper"):
        key_frames(np.ones((10, 7)))


def test_key_frames_match_the_recorded_ones(samples):
    for ep in samples:
        kf = key_frames(ep.gripper)
        assert (kf.close, kf.open) == (ep.gesture["pick_frame"], ep.gesture["place_frame"])


# --- the detector ----------------------------------------------------------------------------------

def test_shipped_detector_is_small_and_loads_weights_only():
    path = shipped_detector_path()
    assert path.stat().st_size < 2_000_000
    ckpt = torch.load(path, map_location="cpu", weights_only=True)
    assert ckpt["optimizer"] is None and "template" in ckpt
    info = json.loads(path.with_suffix(".json").read_text())
    assert info["metrics"]["train_frames"] >= 400 and "val_median_px" in info["metrics"]


def test_detector_finds_the_gripper_on_sample_frames(samples):
    det = default_detector()
    for ep in samples:
        kf = key_frames(ep.gripper)
        truth = gripper_points(ep)
        for t in (kf.close, kf.open):
            d = det.detect(ep.frames[t])[0]
            assert d.confidence > 0.5
            assert np.hypot(d.x - truth[t, 0], d.y - truth[t, 1]) < 2.0


def test_detector_heatmaps_and_wrong_size(samples):
    det = default_detector()
    hm = det.heatmaps(samples[0].frames[:2])
    assert hm.shape == (2, 32, 48) and 0 <= hm.min() and hm.max() <= 1
    with pytest.raises(ValueError, match="resize"):
        det.detect(np.zeros((1, 32, 48, 3), np.uint8))


def test_a_brief_training_run_gives_a_loadable_checkpoint(samples, tmp_path):
    data = training_frames(samples, n_frames=24)
    assert len(data.frames) == 24 + len(data.seeds)       # and one empty scene per episode
    assert not data.visible[-1] and data.visible[:24].all()
    det, res = train_detector(data, training=DetectorTraining(steps=3, batch_size=4), run_dir=tmp_path,
                              progress=False)
    assert len(res.losses) == 3 and all(np.isfinite(res.losses))
    again = load_detector(tmp_path / "checkpoint.pt")
    x = samples[0].frames[:1]
    assert np.allclose(again.heatmaps(x), det.heatmaps(x), atol=1e-6)


def test_ship_detector_writes_weights_a_template_and_provenance(tmp_path):
    from ttlib.labeling.detector import ship_detector

    target = tmp_path / "ship" / "checkpoint.pt"
    info = ship_detector(sample_episodes_dir(), target=target, run_dir=tmp_path / "run", n_frames=16,
                         training=DetectorTraining(steps=2, batch_size=2))
    ckpt = torch.load(target, map_location="cpu", weights_only=True)
    assert ckpt["optimizer"] is None and ckpt["template"].shape == (13, 17, 3)
    meta = json.loads(target.with_suffix(".json").read_text())
    assert meta["metrics"]["train_frames"] == info["train_frames"] and meta["step"] == 2
    assert load_detector(target).image_hw == (64, 96) and load_template_detector(target).image_hw == (64, 96)


def test_training_refuses_mismatched_input(samples):
    with pytest.raises(TypeError, match="LabelledFrames"):
        train_detector(samples[0].frames)


def test_template_baseline(samples):
    data = training_frames(samples, n_frames=40)
    tm = TemplateDetector.fit(data)
    shipped = load_template_detector()
    assert shipped.template.shape == tm.template.shape
    ep = samples[0]
    d = tm.detect(ep.frames[ep.gesture["pick_frame"]])[0]
    assert -1 <= d.confidence <= 1 and 0 <= d.x < 96 and 0 <= d.y < 64
    with pytest.raises(ValueError, match="resize"):
        tm.detect(np.zeros((64, 64, 3), np.uint8))


# --- tracking --------------------------------------------------------------------------------------

def test_tracking_follows_the_released_block_to_rest(samples):
    for ep in samples:
        g = ep.gesture
        colour = ep.frames[0][int(round(g["pick_px"][1])), int(round(g["pick_px"][0]))]
        tr = track_object(ep.frames, g["place_frame"], g["place_px"], colour)
        assert not tr.lost, tr.reason
        assert tr.rest is not None and tr.rest >= g["place_frame"]
        assert len(tr.points) == len(ep) - g["place_frame"]
        assert np.hypot(*np.subtract(tr.end_px, landing_truth(ep))) < 2.0


def test_tracking_loses_an_object_that_is_not_there(samples):
    ep = samples[0]
    g = ep.gesture
    tr = track_object(ep.frames, g["place_frame"], g["place_px"], colour=(255, 0, 255))
    assert tr.lost and "lost track" in tr.reason


def test_tracking_refuses_a_start_outside_the_video(samples):
    with pytest.raises(ValueError, match="outside"):
        track_object(samples[0].frames, 10_000, (10, 10))


# --- the pipeline and its filters ------------------------------------------------------------------

def test_label_episode_recovers_the_recorded_points(samples):
    for ep in samples:
        lab = label_episode(ep)
        assert lab.ok, lab.reason
        assert (lab.pick_frame, lab.place_frame) == (ep.gesture["pick_frame"], ep.gesture["place_frame"])
        assert np.hypot(*np.subtract(lab.pick_px, ep.gesture["pick_px"])) < 2.0
        assert np.hypot(*np.subtract(lab.place_px, ep.gesture["place_px"])) < 2.0
    res = summarize(samples, [label_episode(ep) for ep in samples])
    assert res["yield"] == 1.0 and res["episodes"] == len(samples) and res["median_px"] < 2.0


def test_no_grasp_is_rejected_with_its_reason(samples):
    ep = copy.copy(samples[0])
    ep.gripper = np.ones_like(ep.gripper)
    lab = label_episode(ep)
    assert not lab.ok and lab.rule == "no_grasp" and "never closes" in lab.reason
    assert lab.pick_px is None and lab.place_px is None


def test_a_video_of_another_size_is_rejected(samples):
    ep = copy.copy(samples[0])
    ep.frames = ep.frames[:, ::2, ::2]
    lab = label_episode(ep)
    assert not lab.ok and lab.rule == "video" and "resize" in lab.reason


def test_a_gripper_never_in_view_is_rejected(samples):
    ep = copy.copy(samples[0])
    table = np.median(ep.frames[0].reshape(-1, 3), axis=0).astype(np.uint8)
    ep.frames = np.broadcast_to(table, ep.frames.shape).copy()
    lab = label_episode(ep)
    assert not lab.ok and lab.rule == "not_in_view" and "never in view" in lab.reason


class FixedDetector:
    """Returns the detections it is given, in turn: to drive each filter."""
    kind = "learned"
    image_hw = (64, 96)

    def __init__(self, dets):
        self.dets = list(dets)

    def detect(self, frames):
        n = len(np.asarray(frames))
        out, self.dets = self.dets[:n], self.dets[n:]
        return out or [Detection(50.0, 30.0, 0.0)] * n


@pytest.mark.parametrize("pick, place, rule, words", [
    ([(20, 30, 0.1)] * 3, [(60, 30, 0.9)] * 3, "low_confidence", "confidence is 0.10"),
    ([(20, 30, 0.9), (24, 30, 0.9), (20, 30, 0.9)], [(60, 30, 0.9)] * 3, "unstable", "px apart"),
    ([(20, 30, 0.9)] * 3, [(22, 31, 0.9)] * 3, "too_close", "only 2.2 px apart"),
    ([(2, 2, 0.9)] * 3, [(93, 61, 0.9)] * 3, "too_far", "farther than the workspace"),
    ([(0.5, 30, 0.9)] * 3, [(60, 30, 0.9)] * 3, "edge", "image's edge"),
])
def test_each_filter_says_why(samples, pick, place, rule, words):
    det = FixedDetector([Detection(*d) for d in pick + place] + [Detection(50, 30, 0.9)] * 100)
    lab = label_episode(samples[0], det, LabelFilters())
    assert not lab.ok and lab.rule == rule, (lab.rule, lab.reason)
    assert words in lab.reason


def test_auto_gesture_is_a_copy_with_the_automatic_points(samples):
    ep = samples[0]
    before = copy.deepcopy(ep.gesture)
    g = auto_gesture(ep)
    assert ep.gesture == before and set(g) == set(before)
    assert g["pick_frame"] == before["pick_frame"] and g["pick_px"] != before["pick_px"]
    kept, labels = auto_labelled(samples[:2])
    assert len(kept) == 2 and kept[0].gesture == g and samples[0].gesture == before
    bad = copy.copy(ep)
    bad.gripper = np.ones_like(ep.gripper)
    with pytest.raises(ValueError, match="no automatic label"):
        auto_gesture(bad)


# --- the benchmark ---------------------------------------------------------------------------------

def _check_shape(res):
    for key in ("in_distribution", "ood", "classical_baseline", "classical_baseline_ood"):
        r = res[key]
        assert {"median_px", "p90_px", "yield", "episodes", "points", "rejected"} <= set(r)
        assert set(r["points"]) == {"pick", "place", "landing"}
        assert 0 <= r["yield"] <= 1
    a = res["alignment_auto_vs_recorded"]
    assert {"auto", "recorded"} <= set(a)


def test_bench_json_on_the_sample_folder(tmp_path):
    from ttlib.bench import labeling

    out = tmp_path / "labeling.json"
    assert labeling.main(["--episodes", "2", "--data", str(sample_episodes_dir()), "--json", str(out), "--no-progress"]) == 0
    res = json.loads(out.read_text())
    _check_shape(res)
    assert res["in_distribution"]["episodes"] == 2 and res["ood"]["episodes"] == 2


def test_bench_records_its_own_episodes(tmp_path):
    from ttlib.bench import labeling

    res = labeling.run(1, range(2_100_000, 2_100_010), range(3_100_000, 3_100_010), progress=False)
    _check_shape(res)
    assert res["in_distribution"]["episodes"] == 1
    assert res["seeds"] == f"2100000:{2100001 + len(res['expert_failures_skipped']['in_distribution'])}"


def test_bench_alignment_is_null_without_its_file(tmp_path):
    from ttlib.bench.labeling import alignment_entry

    a = alignment_entry(tmp_path / "missing.json")
    assert a["auto"] is None and a["recorded"] is None and "not measured" in a["reason"]
    cell = lambda i, o: {"in_distribution": {"deictic": i}, "ood": {"deictic": o}}
    (tmp_path / "a.json").write_text(json.dumps({"variants": {"full": cell(0.52, 0.4)}}))
    assert alignment_entry(tmp_path / "a.json")["auto"] is None   # the auto-label row is still missing
    (tmp_path / "a.json").write_text(json.dumps({"variants": {"full": cell(0.52, 0.4), "auto_labels": cell(0.5, 0.45)}}))
    a = alignment_entry(tmp_path / "a.json")
    assert (a["auto"], a["recorded"]) == (0.5, 0.52) and a["ood"] == {"auto": 0.45, "recorded": 0.4}


def test_bench_refuses_seeds_outside_the_test_ranges():
    from ttlib.bench import labeling

    with pytest.raises(SystemExit):
        labeling.main(["--seeds", "0:10"])
