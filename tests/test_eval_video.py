"""Video metrics: PSNR, SSIM, the Frechet distance and the course's feature network."""
import math

import numpy as np
import pytest
import torch

from ttlib.eval.video import (VideoFeatureNet, compare_videos, frechet_distance, mean_psnr, psnr,
                              reorder_clips, moving_windows, ssim, ssim_by_frame, ssim_by_region, ssim_frames, ssim_map,
                              train_feature_net, ttfd)


pytestmark = pytest.mark.usefixtures("one_torch_thread")


def videos(b=2, t=3, seed=0):
    g = torch.Generator().manual_seed(seed)
    base = torch.rand(b, t, 3, 1, 1, generator=g) * 0.5 + 0.25
    return (base + 0.1 * torch.randn(b, t, 3, 32, 40, generator=g)).clamp(0, 1)


def test_psnr_identical_is_inf_and_capped_in_the_mean():
    v = videos()
    p = psnr(v, v)
    assert p.shape == (2,) and torch.isinf(p).all()
    assert mean_psnr(p) == 100.0
    noisy = (v + 0.01 * torch.randn_like(v))
    assert psnr(noisy, v)[0] == pytest.approx(40.0, abs=0.5)    # MSE 1e-4 -> 40 dB
    u8 = (v * 255).round().to(torch.uint8)
    assert math.isinf(compare_videos(u8, u8)["psnr_db_per_video"][0])


def test_ssim_is_one_for_identical_and_falls_with_noise():
    v = videos()
    assert torch.allclose(ssim(v, v), torch.ones(2), atol=1e-6)
    g = torch.Generator().manual_seed(3)
    s = [float(ssim((v + a * torch.randn(v.shape, generator=g)).clamp(0, 1), v).mean())
         for a in (0.02, 0.1, 0.3)]
    assert 1 > s[0] > s[1] > s[2]
    assert ssim(v[0], v[0]).shape == (1,)                     # one video (T, 3, H, W)


def test_ssim_map_averages_to_ssim_and_splits_still_from_moving():
    x = videos(1, 4)
    frames = x[0]
    torch.testing.assert_close(ssim_map(frames, frames.flip(0)).flatten(1).mean(1),
                               ssim_frames(frames, frames.flip(0)))
    # the target: its frame 0 held still, but for a square that changes in frames 1..3
    target = x[:, :1].repeat(1, 4, 1, 1, 1).clone()
    target[:, 1:, :, 4:10, 20:28] = 1 - target[:, 1:, :, 4:10, 20:28]
    copy = target[:, :1].repeat(1, 4, 1, 1, 1)
    split = ssim_by_region(copy, target)
    assert split["still"] == pytest.approx(1.0)                 # copying is perfect where nothing moves
    assert split["moving"] < 0.9
    # of the 22 x 30 valid windows (11 x 11), those whose top-left corner lies up to 10 px above
    # or left of the square's rows 4-9 and columns 20-27 see it: rows 0-9 (the image's edge cuts
    # the rest) and columns 10-27
    assert split["moving_fraction"] == pytest.approx(10 * 18 / (22 * 30))
    noisy = (target + 0.05 * torch.randn(target.shape, generator=torch.Generator().manual_seed(1))).clamp(0, 1)
    both = ssim_by_region(noisy, target)
    assert both["still"] < 1.0 and both["moving"] > split["moving"]
    f = both["moving_fraction"]                                 # the split is of the same average
    assert float(ssim(noisy[:, 1:], target[:, 1:])[0]) == pytest.approx((1 - f) * both["still"] + f * both["moving"])
    assert moving_windows(target).shape == (1, 3, 22, 30)
    assert moving_windows(target)[0, 0, 0:10, 10:28].all() and moving_windows(target).sum() == 3 * 10 * 18
    with pytest.raises(ValueError, match="T >= 2"):
        ssim_by_region(target[:, :1], target[:, :1])


def test_ssim_by_frame_splits_each_frame_as_ssim_by_region_splits_the_clip():
    x = videos(2, 4, seed=5)
    target = x[:, :1].repeat(1, 4, 1, 1, 1).clone()
    target[:, 3, :, 4:10, 20:28] = 1 - target[:, 3, :, 4:10, 20:28]     # only frame 3 changes
    copy = target[:, :1].repeat(1, 4, 1, 1, 1)
    rows = ssim_by_frame(copy, target)
    assert [r["frame"] for r in rows] == [1, 2, 3]
    assert rows[0]["ssim"] == pytest.approx(1.0) and math.isnan(rows[0]["moving"]) and rows[0]["moving_fraction"] == 0
    assert rows[2]["still"] == pytest.approx(1.0) and rows[2]["moving"] < 0.9
    noisy = (target + 0.05 * torch.randn(target.shape, generator=torch.Generator().manual_seed(2))).clamp(0, 1)
    per = ssim_by_frame(noisy, target)
    whole = ssim_by_region(noisy, target)
    assert np.mean([r["ssim"] for r in per]) == pytest.approx(float(ssim(noisy[:, 1:], target[:, 1:]).mean()))
    # frame 3 holds every moving window of the clip
    assert per[2]["moving"] == pytest.approx(whole["moving"])


def test_metric_inputs_are_checked():
    with pytest.raises(ValueError, match="same shape"):
        psnr(videos(t=3), videos(t=2))
    with pytest.raises(ValueError, match="channel-last"):
        ssim(torch.zeros(1, 2, 32, 40, 3), torch.zeros(1, 2, 32, 40, 3))


def test_frechet_distance_zero_for_identical_and_grows_with_shift():
    rng = np.random.default_rng(0)
    a = rng.normal(size=(200, 6))
    assert frechet_distance(a, a) == pytest.approx(0.0, abs=1e-6)
    d = [frechet_distance(a, a + s) for s in (0.5, 1.0, 2.0)]
    assert d[0] < d[1] < d[2] and d[1] == pytest.approx(6.0, rel=1e-6)   # a pure shift: ||mu||^2
    few = rng.normal(size=(5, 6))                                          # singular covariance
    assert np.isfinite(frechet_distance(few, few + 0.1))
    with pytest.raises(ValueError, match="at least 2"):
        frechet_distance(a[:1], a)


def test_feature_net_shapes_order_labels_and_training():
    clips = (torch.rand(6, 4, 3, 64, 96) * 255).to(torch.uint8)
    net = VideoFeatureNet(width=(8, 8, 16, 16), dim=16)
    assert net.features(clips).shape == (6, 16)
    r = reorder_clips(clips, torch.tensor([0, 1, 2, 0, 1, 2]))
    assert torch.equal(r[0], clips[0]) and torch.equal(r[1], clips[1].flip(0))
    net, res = train_feature_net(clips, relations=torch.tensor([0, 1, 2, 0, 1, 2]), steps=2,
                                 batch_size=4, progress=False, width=(8, 8, 16, 16), dim=16)

    assert len(res.losses) == 2 and net.relation_head.out_features == 3
    assert ttfd(net, clips, clips) == pytest.approx(0.0, abs=1e-6)
