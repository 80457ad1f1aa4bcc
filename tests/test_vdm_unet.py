"""The video UNet: shapes, the alpha blender, and that temporal layers (and only they) mix frames."""
import pytest
import torch

from ttlib.vdm.blocks import AlphaBlender, spatial_only
from ttlib.vdm.time_ids import make_time_ids
from ttlib.vdm.unet import (FirstFrameUNet, UNetConfig, VideoUNet, concat_first_frame,
                            count_parameters, describe_shapes)


pytestmark = pytest.mark.usefixtures("one_torch_thread")


TINY = UNetConfig(channels=(8, 16, 16), attention=(False, True, True), head_dim=8)


def tiny_unet():
    torch.manual_seed(0)
    return VideoUNet(TINY).eval()


def inputs(b=1, t=4, hw=(8, 12), ctx_len=5):
    g = torch.Generator().manual_seed(1)
    return (torch.randn(b, t, 8, *hw, generator=g), torch.zeros(b),
            torch.randn(b, ctx_len, 384, generator=g), make_time_ids(b))


def test_alpha_blender_starts_at_half():
    blend = AlphaBlender()
    assert float(blend.alpha.detach()) == pytest.approx(0.5)
    s, t = torch.ones(3), torch.zeros(3)
    assert torch.allclose(blend(s, t), torch.full((3,), 0.5))


def test_every_blender_of_the_unet_starts_at_half():
    blenders = [m for m in tiny_unet().modules() if isinstance(m, AlphaBlender)]
    assert len(blenders) > 5
    assert all(float(b.alpha.detach()) == pytest.approx(0.5) for b in blenders)


def test_output_shape_and_describe_shapes():
    model = tiny_unet()
    x, c, ctx, ids = inputs(b=2, t=3)
    with torch.no_grad():
        out = model(x, c, ctx, ids)
    assert out.shape == (2, 3, 4, 8, 12)
    rows = describe_shapes(model, batch=1, num_frames=3, latent_hw=(8, 12), context_len=5)
    names = [r[0] for r in rows]
    assert names[:3] == ["time_embed", "conv_in", "down_blocks.0"] and "mid_block" in names
    assert dict(rows)["mid_block"] == (3, 16, 2, 3)          # frames folded into the batch
    assert rows[-1][1] == (1, 3, 4, 8, 12)
    assert count_parameters(model) > 0


def test_temporal_layers_mix_frames_and_alpha_one_keeps_frames_independent():
    model = tiny_unet()
    x, c, ctx, ids = inputs()
    x2 = x.clone()
    x2[:, 0] += 1.0                                           # change frame 0 only
    with torch.no_grad():
        a, b = model(x, c, ctx, ids), model(x2, c, ctx, ids)
        assert (a[:, 1:] - b[:, 1:]).abs().max() > 1e-4       # the other frames noticed
        with spatial_only(model):
            a1, b1 = model(x, c, ctx, ids), model(x2, c, ctx, ids)
    assert torch.allclose(a1[:, 1:], b1[:, 1:], atol=1e-6)    # an image model, frame by frame
    assert (a1[:, 0] - b1[:, 0]).abs().max() > 1e-4
    assert all(m.override is None for m in model.modules() if isinstance(m, AlphaBlender))


def test_residuals_are_added_to_skips_and_middle():
    model = tiny_unet()
    x, c, ctx, ids = inputs()
    zeros = [torch.zeros(4, ch, *hw) for ch, hw in zip(
        model.skip_channels, [(8, 12)] * 2 + [(4, 6)] * 2 + [(2, 3)] * 2)]
    with torch.no_grad():
        base = model(x, c, ctx, ids)
        same = model(x, c, ctx, ids, down_residuals=zeros, mid_residual=torch.zeros(4, 16, 2, 3))
        moved = model(x, c, ctx, ids, mid_residual=torch.ones(4, 16, 2, 3))
    assert torch.allclose(base, same) and not torch.allclose(base, moved)
    with pytest.raises(ValueError, match="one per skip"):
        model(x, c, ctx, ids, down_residuals=zeros[:-1])


def test_first_frame_wrapper_and_bad_shapes():
    model = tiny_unet()
    net = FirstFrameUNet(model)
    noisy, first = torch.randn(1, 4, 4, 8, 12), torch.randn(1, 4, 8, 12)
    assert concat_first_frame(noisy, first).shape == (1, 4, 8, 8, 12)
    with torch.no_grad():
        assert net(noisy, torch.zeros(1), first, torch.randn(1, 5, 384), make_time_ids(1)).shape == noisy.shape
    with pytest.raises(ValueError, match="first_latent"):
        concat_first_frame(noisy, torch.randn(1, 4, 16, 24))
    x, c, ctx, ids = inputs()
    with pytest.raises(ValueError, match=r"\(B, T, 8, h, w\)"):
        model(x[:, :, :4], c, ctx, ids)
    with pytest.raises(ValueError, match="divisible"):
        model(torch.randn(1, 2, 8, 6, 12), c, ctx, ids)
    with pytest.raises(ValueError, match="context"):
        model(x, c, torch.randn(1, 5, 100), ids)


def test_profile_configs_build():
    for name in ("ci", "laptop", "gpu"):
        UNetConfig.from_profile(name)


def test_pooled_context_starts_as_a_no_op_then_makes_the_prompt_reach_every_block():
    from dataclasses import replace

    from ttlib.vdm.model import VideoModel
    from ttlib.vdm.training import init_weights

    torch.manual_seed(0)
    pooled = replace(TINY, pooled_context=True)
    assert "pooled_context" not in TINY.to_dict() and pooled.to_dict()["pooled_context"]
    plain, net = VideoUNet(TINY), VideoUNet(pooled)
    missing, _ = net.load_state_dict(plain.state_dict(), strict=False)
    assert missing and all("context_embed" in k for k in missing)
    x, tid = torch.randn(2, 3, 8, 8, 12), make_time_ids(2, 7, 200, 0.1)
    ctx, mask = torch.randn(2, 5, 384), torch.tensor([[1, 1, 0, 0, 1], [1, 1, 1, 1, 1]]).bool()
    torch.testing.assert_close(net(x, torch.zeros(2), ctx, tid, context_mask=mask),
                               plain(x, torch.zeros(2), ctx, tid, context_mask=mask))   # zero last layer
    torch.nn.init.normal_(net.context_embed[2].weight)
    a = net(x, torch.zeros(2), ctx, tid, context_mask=mask)
    masked_out = ctx.clone()
    masked_out[0, 2:4] = 100.0                                 # padding: never pooled
    torch.testing.assert_close(net(x, torch.zeros(2), masked_out, tid, context_mask=mask)[0], a[0])
    # the same weights into a VideoModel: init_weights accepts a source without the new path
    small = dict(channels=[8, 16, 16], attention=[False, True, True], head_dim=8)
    base = VideoModel(unet=small, mode="V")
    init_weights(VideoModel(unet={**small, "pooled_context": True}, mode="VL"), base)


def test_cross_only_level_starts_as_a_no_op_then_each_pixel_reads_the_context():
    from dataclasses import replace

    from ttlib.vdm.model import VideoModel
    from ttlib.vdm.training import init_weights

    torch.manual_seed(0)
    cross = replace(TINY, attention=("cross", True, True))
    assert cross.to_dict()["attention"] == ["cross", True, True]
    plain, net = VideoUNet(TINY), VideoUNet(cross)
    missing, unexpected = net.load_state_dict(plain.state_dict(), strict=False)
    assert missing and all(".text_attn." in k for k in missing) and not unexpected
    assert net.down_blocks[0].attn is None and len(net.down_blocks[0].text_attn) == 1
    assert len(net.up_blocks[-1].text_attn) == 2            # one per skip the top level eats
    x, c, ctx, tid = inputs(b=2)
    torch.testing.assert_close(net(x, c, ctx, tid), plain(x, c, ctx, tid))   # zero output layer
    for block in (net.down_blocks[0], net.up_blocks[-1]):
        for layer in block.text_attn:
            torch.nn.init.normal_(layer.attn.out.weight, std=0.5)
    # the top level now reads the context too: changing it moves the output otherwise than in
    # the same network without the cross-only layers
    other = ctx.clone()
    other[:, 1] += 3.0
    assert not torch.allclose(net(x, c, ctx, tid), plain(x, c, ctx, tid), atol=1e-4)
    assert not torch.allclose(net(x, c, ctx, tid) - net(x, c, other, tid),
                              plain(x, c, ctx, tid) - plain(x, c, other, tid), atol=1e-4)
    small = dict(channels=[8, 16, 16], attention=[False, True, True], head_dim=8)
    init_weights(VideoModel(unet={**small, "attention": ["cross", True, True]}, mode="VL"),
                 VideoModel(unet=small, mode="V"))


def test_bad_attention_entry_says_what_is_allowed():
    with pytest.raises(ValueError, match="True, False or 'cross'"):
        UNetConfig(channels=(8, 16), attention=("yes", True), head_dim=8)
