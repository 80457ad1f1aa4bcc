"""Conditioning: the context's shape and normalisation, dropout rates, time ids, bad input."""
import pytest
import torch

from ttlib.vdm.conditioning import (VideoConditioner, apply_dropout, conditioning_dropout,
                                    normalize_context)
from ttlib.vdm.time_ids import make_time_ids, noise_augment


pytestmark = pytest.mark.usefixtures("one_torch_thread")


FIRST = torch.randint(0, 256, (2, 3, 64, 96), generator=torch.Generator().manual_seed(0),
                      dtype=torch.uint8)


@pytest.fixture(scope="module")
def vl():
    torch.manual_seed(0)
    return VideoConditioner(mode="VL", text_len=16, image_width=(8, 16, 32))


def test_vl_context_shape_mask_and_layernorm(vl):
    ctx, mask = vl(FIRST, ["put the red cube in front of the blue cube", "stack the cube"])
    assert ctx.shape == (2, 17, 384) and mask.shape == (2, 17)
    assert mask[:, -1].all() and mask[0].sum() > mask[1].sum()        # longer prompt, more tokens
    assert torch.allclose(ctx.mean(-1), torch.zeros(2, 17), atol=1e-5)
    assert torch.allclose(ctx.var(-1, unbiased=False), torch.ones(2, 17), atol=1e-3)
    null, null_mask = vl.null_context(2)
    assert null.shape == ctx.shape and null.abs().sum() == 0 and null_mask.all()


def test_vision_only_mode_has_one_token():
    v = VideoConditioner(mode="V", image_width=(8, 16, 32))
    ctx, mask = v(FIRST)
    assert ctx.shape == (2, 1, 384) and mask.all()
    assert torch.allclose(ctx.mean(-1), torch.zeros(2, 1), atol=1e-5)
    assert torch.allclose(normalize_context(torch.randn(2, 3, 384) * 5 + 2).var(-1, unbiased=False),
                          torch.ones(2, 3), atol=1e-3)


def test_bad_input_is_refused_clearly(vl):
    with pytest.raises(ValueError, match="non-empty"):
        vl(FIRST, ["stack it", "  "])
    with pytest.raises(ValueError, match="one prompt per clip"):
        vl(FIRST, ["stack it"])
    with pytest.raises(ValueError, match=r"\(B, 3, 64, 96\)"):
        vl(torch.zeros(2, 3, 32, 48, dtype=torch.uint8), ["a", "b"])
    with pytest.raises(ValueError, match="uint8"):
        vl(torch.zeros(2, 3, 64, 96, dtype=torch.int32), ["a", "b"])
    with pytest.raises(ValueError, match="mode"):
        VideoConditioner(mode="VLG")


def test_dropout_rates_follow_svd_xtend():
    n = 20_000
    dc, dl = conditioning_dropout(n, p=0.1, generator=torch.Generator().manual_seed(0))
    assert dc.float().mean() == pytest.approx(0.2, abs=0.015)
    assert dl.float().mean() == pytest.approx(0.2, abs=0.015)
    assert (dc & dl).float().mean() == pytest.approx(0.1, abs=0.01)
    assert (~dc & ~dl).float().mean() == pytest.approx(0.7, abs=0.015)
    ctx, mask, lat = torch.ones(2, 3, 384), torch.tensor([[True, False, True]] * 2), torch.ones(2, 4, 16, 24)
    c2, m2, l2 = apply_dropout(ctx, mask, lat, torch.tensor([True, False]), torch.tensor([False, True]))
    assert c2[0].abs().sum() == 0 and torch.equal(c2[1], ctx[1]) and m2[0].all()
    assert torch.equal(l2[0], lat[0]) and l2[1].abs().sum() == 0 and ctx.sum() == ctx.numel()


def test_time_ids_and_noise_augmentation():
    ids = make_time_ids(3)
    assert ids.shape == (3, 3) and ids[0].tolist() == pytest.approx([7.0, 200.0, 0.1])
    x = torch.zeros(1000, 10)
    assert float(noise_augment(x, 0.1, torch.Generator().manual_seed(0)).std()) == pytest.approx(0.1, rel=0.05)
    with pytest.raises(ValueError):
        make_time_ids(2, noise_aug_strength=-1)
