"""Video metrics: PSNR, SSIM, the Frechet distance and the course's feature network."""
import math

import numpy as np
import pytest
import torch

from ttlib.eval.video import (VideoFeatureNet, compare_videos, frechet_distance, mean_psnr, psnr,
                              reorder_clips, ssim, train_feature_net, ttfd)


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
