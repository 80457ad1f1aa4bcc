"""The gesture ControlNet: gesture images, the zero-init property, a frozen UNet, checkpoints, sampling."""
import numpy as np
import pytest
import torch

from ttlib.data.gestures import GREEN, RED, check_gesture, gesture_clip, key_frames, square_side
from ttlib.vdm.controlnet import (BranchConfig, GestureVideoModel, export_branch, gesture_latents,
                                  load_gesture_model)
from ttlib.vdm.gesture_training import GestureClipDataset, gesture_loss, inference_key_frames, train_gesture_branch
from ttlib.vdm.model import VideoModel
from ttlib.vdm.sampling import generate
from ttlib.vdm.unet import concat_first_frame

from test_vdm_training import TINY_UNET, ae, episodes  # noqa: F401 (the same tiny fixtures)

HW = (64, 96)


def tiny_base(mode="VL", seed=0, **unet):
    torch.manual_seed(seed)
    return VideoModel(unet={**TINY_UNET, **unet}, mode=mode, image_width=(8, 16, 16), num_frames=4).eval()


def random_inputs(model, b=2, t=4, seed=1):
    g = torch.Generator().manual_seed(seed)
    x = torch.randn(b, t, 4, 16, 24, generator=g)
    first = torch.randn(b, 4, 16, 24, generator=g)
    ctx = torch.randn(b, 5, 384, generator=g)
    mask = torch.ones(b, 5, dtype=torch.bool)
    gest = torch.randn(b, t, 4, 16, 24, generator=g)
    return x, first, ctx, mask, gest


# -- gesture images --------------------------------------------------------------------------------
def test_gesture_images_put_each_point_in_its_frame_and_colour():
    images, frames = gesture_clip(HW, (20, 30), (70, 10), (2, 5), num_frames=8)
    assert images.shape == (2, 3, 64, 96) and frames.tolist() == [2, 5]
    assert 0.0 <= float(images.min()) and float(images.max()) <= 1.0
    red, green = images
    # the darkest green channel of the red image (red square: G = B = 0) sits on the point
    for img, (x, y), off in ((red, (20, 30), 1), (green, (70, 10), 0)):
        darkest = img[off].flatten().argmin()
        assert (int(darkest % 96), int(darkest // 96)) == (x, y)
    assert float(red[0, 30, 20]) > 0.9 and float(red[1, 30, 20]) < 0.6        # red: R high, G low
    assert float(green[1, 10, 70]) > 0.9 and float(green[0, 10, 70]) < 0.6    # green: G high, R low
    assert float(red[:, 0, 95].min()) > 0.99                                  # white far away
    assert square_side(96) == 5 and square_side(384) == 21


def test_key_frames_follow_the_grasp_and_release_red_first():
    idx = torch.tensor([0, 10, 20, 30, 40, 50, 60, 70])
    assert key_frames(idx, 22, 48) == (2, 5)
    assert key_frames(idx, 0, 3) == (1, 2)          # never on frame 0, red before green
    assert key_frames(idx, 41, 41) == (4, 5)        # the same frame: moved apart
    assert key_frames(idx, 69, 70) == (6, 7)
    assert inference_key_frames(torch.tensor([[2, 5], [3, 5], [2, 6]])) == (2, 5)


def test_gesture_latents_are_zero_outside_the_key_frames(ae):
    images, frames = gesture_clip(HW, (20, 30), (70, 10), (1, 3), num_frames=4)
    z = gesture_latents(ae, images[None], frames[None], 4)
    assert z.shape == (1, 4, 4, 16, 24)
    assert z[0, [0, 2]].abs().sum() == 0 and z[0, 1].abs().sum() > 0 and z[0, 3].abs().sum() > 0


def test_bad_gestures_say_what_to_pass():
    with pytest.raises(ValueError, match="outside the 96 x 64 frame"):
        check_gesture(((100, 3), (4, 5)), HW)
    with pytest.raises(ValueError, match="finite"):
        check_gesture(((float("nan"), 3), (4, 5)), HW)
    with pytest.raises(ValueError, match="two .x, y. points"):
        check_gesture(((1, 2),), HW)
    with pytest.raises(ValueError, match="not a dict"):
        check_gesture({"pick_px": (1, 2)}, HW)
    with pytest.raises(ValueError, match="red before"):
        gesture_clip(HW, (1, 2), (3, 4), (3, 2), num_frames=8)
    assert check_gesture(((5, 5), (5, 5)), HW) == ((5.0, 5.0), (5.0, 5.0))   # the same pixel is allowed


# -- the branch --------------------------------------------------------------------------------------
@pytest.mark.parametrize("init,pointer", [("copy", False), ("zero", False), ("copy", True)])
def test_a_fresh_branch_leaves_the_unet_output_unchanged(init, pointer):
    base = tiny_base(pooled_context=True)
    model = GestureVideoModel(base, BranchConfig(conv_in_init=init, pointer=pointer)).eval()
    x, first, ctx, mask, gest = random_inputs(model)
    for sigma in (0.05, 1.0, 30.0):
        want = base.denoiser(x, sigma, first_latent=first, context=ctx,
                             time_ids=base.time_ids(2), context_mask=mask)
        got = model.denoise(x, sigma, first, ctx, mask, gest)
        assert torch.allclose(got, want, atol=1e-6)


def test_the_branch_is_a_copy_of_the_encoder_and_its_input_sees_twelve_channels():
    base = tiny_base()
    model = GestureVideoModel(base)
    unet, br = model.unet, model.branch
    assert br.conv_in.in_channels == 12
    assert torch.equal(br.conv_in.weight[:, :8], unet.conv_in.weight)
    assert br.conv_in.weight[:, 8:].abs().sum() == 0
    for a, b in zip(br.down_blocks.state_dict().values(), unet.down_blocks.state_dict().values()):
        assert torch.equal(a, b)
    assert len(br.zero_convs) == len(unet.skip_channels)
    naive = GestureVideoModel(tiny_base(), BranchConfig(inputs="gesture"))
    assert naive.branch.conv_in.in_channels == 4


def test_one_training_step_changes_the_branch_and_no_unet_parameter(episodes, ae):
    base = tiny_base()
    model = GestureVideoModel(base).train()
    before = {k: v.clone() for k, v in model.unet.state_dict().items()}
    cond_before = {k: v.clone() for k, v in model.conditioner.state_dict().items()}
    branch_before = {k: v.clone() for k, v in model.branch.state_dict().items()}
    data = GestureClipDataset(episodes, ae, num_frames=4, progress=False)
    batch = data.sample(2, torch.Generator().manual_seed(0))
    trainable = [p for p in model.parameters() if p.requires_grad]
    assert trainable and {id(p) for p in trainable} == {id(p) for p in model.branch.parameters()}
    opt = torch.optim.AdamW(trainable, lr=1e-3)
    torch.manual_seed(0)
    loss, _ = gesture_loss(model, batch, motion_weight=4.0, block_weight=16.0, block_weight_all=True,
                           end_weight=6.0)
    assert torch.isfinite(loss)
    loss.backward()
    opt.step()
    assert all(torch.equal(v, before[k]) for k, v in model.unet.state_dict().items())
    assert all(torch.equal(v, cond_before[k]) for k, v in model.conditioner.state_dict().items())
    assert any(not torch.equal(v, branch_before[k]) for k, v in model.branch.state_dict().items())


def test_clips_carry_their_gesture_flipped_with_the_frames(episodes, ae):
    data = GestureClipDataset(episodes, ae, num_frames=4, progress=False, deictic_p=1.0)
    data.flip_p = 1.0
    batch = data.sample(4, torch.Generator().manual_seed(0))
    for b in range(4):
        e = int(batch["episodes"][b])
        g = episodes[e].gesture
        want_x = 95 - g["pick_px"][0] if batch["flipped"][b] else g["pick_px"][0]
        assert batch["gesture_points"][b, 0, 0] == pytest.approx(want_x)
        i, j = batch["gesture_frames"][b].tolist()
        assert 0 < i < j < 4
        assert batch["prompts"][b] == episodes[e].deictic_prompt          # deictic_p = 1
    assert batch["gesture"].shape == batch["latents"].shape


# -- checkpoints and sampling ------------------------------------------------------------------------
@pytest.fixture(scope="module")
def trained(tmp_path_factory, episodes, ae):
    """A tiny V+L+G trained for 2 steps, its base saved as a checkpoint like a shipped one."""
    from ttlib.train import CHECKPOINT_FORMAT, save_checkpoint

    d = tmp_path_factory.mktemp("vlg")
    base = tiny_base()
    base_path = d / "base.pt"
    save_checkpoint(base_path, {"format": CHECKPOINT_FORMAT, "step": 0, "model": base.state_dict(),
                                "optimizer": None, "ema": None, "config": {"video_model": base.settings}})
    res = train_gesture_branch(base_path, episodes, ae, run_dir=d / "run", steps=2, progress=False,
                               profile_name="ci", settings={"batch_size": 2, "ckpt_every": 1},
                               cache_dir=None)
    shipped = export_branch(res.checkpoint, d / "ship" / "checkpoint.pt")
    return base_path, shipped


def test_a_branch_checkpoint_loads_with_weights_only_and_knows_its_unet(trained):
    base_path, shipped = trained
    raw = torch.load(shipped, weights_only=True)
    assert all(k.startswith("branch.") for k in raw["model"])
    model = load_gesture_model(shipped, base=base_path)
    assert model.settings["gesture_branch"]["frames"][0] >= 1
    with pytest.raises(ValueError, match="another configuration"):
        load_gesture_model(shipped, base=tiny_base(channels=(8, 8)))
    with pytest.raises(ValueError, match="other weights"):
        load_gesture_model(shipped, base=tiny_base(seed=5))
    with pytest.raises(ValueError, match="not a gesture-branch checkpoint"):
        load_gesture_model(base_path)


def test_generate_with_a_gesture_model(trained, episodes, ae):
    base_path, shipped = trained
    model = load_gesture_model(shipped, base=base_path)
    ep = episodes[0]
    g = (ep.gesture["pick_px"], ep.gesture["place_px"])
    plan = generate(ep.frames[0], "put this to there", gesture=g, steps=2, model=model, autoencoder=ae)
    assert plan.shape == (4, 64, 96, 3) and np.array_equal(plan[0], ep.frames[0])
    with pytest.raises(ValueError, match="give gesture="):
        generate(ep.frames[0], "put this to there", steps=2, model=model, autoencoder=ae)
    with pytest.raises(ValueError, match="outside"):
        generate(ep.frames[0], "put this there", gesture=((1, 200), (3, 4)), steps=2, model=model,
                 autoencoder=ae)
    with pytest.raises(ValueError, match="no gesture branch"):
        generate(ep.frames[0], "put this there", gesture=g, steps=2, model=tiny_base(), autoencoder=ae)


def test_a_later_phase_starts_from_the_last_phases_branch(trained, episodes, ae, tmp_path, monkeypatch):
    import ttlib.train as train_mod

    base_path, shipped = trained
    start = load_gesture_model(shipped, base=base_path).branch.state_dict()
    seen = {}
    real_fit = train_mod.fit

    def spy(model, *args, **kwargs):      # the weights the second phase's training begins with
        seen.update({k: v.clone() for k, v in model.branch.state_dict().items()})
        return real_fit(model, *args, **kwargs)

    monkeypatch.setattr(train_mod, "fit", spy)
    train_gesture_branch(base_path, episodes, ae, run_dir=tmp_path / "phase2", steps=1, progress=False,
                         profile_name="ci", settings={"batch_size": 2}, cache_dir=None, init=shipped)
    assert seen and all(torch.allclose(seen[k].float(), v.float()) for k, v in start.items())


def test_a_run_resumes_when_its_recipe_gains_a_phase(trained, episodes, ae, tmp_path, monkeypatch):
    import ttlib.config as config_mod
    from ttlib.vdm.gesture_training import RECIPE_KEYS

    base_path, _ = trained
    kw = dict(progress=False, profile_name="ci", settings={"batch_size": 2, "ckpt_every": 1}, cache_dir=None)
    first = train_gesture_branch(base_path, episodes, ae, run_dir=tmp_path / "run", steps=1, **kw)
    stored = torch.load(first.checkpoint, weights_only=True)["config"]["training"]
    assert not set(RECIPE_KEYS) & set(stored)
    real = config_mod.profile_dict

    def longer_recipe(name=None):          # the profile's V+G recipe gains a second phase
        prof = real(name)
        g = prof["vdm"]["gesture"]
        g["phases_V"] = tuple(g.get("phases_V") or ()) + ({"steps": 7},)
        return prof

    monkeypatch.setattr(config_mod, "profile_dict", longer_recipe)
    again = train_gesture_branch(base_path, episodes, ae, run_dir=tmp_path / "run", steps=2, **kw)
    assert torch.load(again.checkpoint, weights_only=True)["step"] == 2


# -- the locator's losses through the branch, and the tuned UNet ---------------------------------------
def test_the_locator_losses_reach_the_branch_through_the_frozen_unet(episodes, ae):
    model = GestureVideoModel(tiny_base(locator=True)).train()
    data = GestureClipDataset(episodes, ae, num_frames=4, progress=False, deictic_p=1.0)
    batch = data.sample(3, torch.Generator().manual_seed(0))
    torch.manual_seed(0)
    loss, info = gesture_loss(model, batch, cond_dropout=0.0, locator_weight=1.0, track_weight=1.0,
                              locator_clips=1)
    assert info["locator_loss"] > 0 and info["track_loss"] > 0
    # the locator's part alone: the UNet's frozen head reads features the branch's residuals change
    model.zero_grad()
    torch.manual_seed(0)
    l1, _ = gesture_loss(model, batch, cond_dropout=0.0, locator_weight=1.0, locator_clips=1)
    l1.backward()
    assert model.branch.zero_convs[0].weight.grad.abs().sum() > 0
    assert all(p.grad is None for p in model.unet.parameters())
    with pytest.raises(ValueError, match="locator_clips"):
        gesture_loss(model, batch, locator_weight=1.0, locator_clips=3)
    with pytest.raises(ValueError, match="locator=True"):
        gesture_loss(GestureVideoModel(tiny_base()), batch, locator_weight=1.0)


def test_a_tuned_unet_trains_its_own_copy_and_ships_with_the_branch(episodes, ae, tmp_path):
    from ttlib.train import CHECKPOINT_FORMAT, save_checkpoint
    from ttlib.vdm.controlnet import unet_fingerprint

    base = tiny_base()
    base_path = tmp_path / "base.pt"
    save_checkpoint(base_path, {"format": CHECKPOINT_FORMAT, "step": 0, "model": base.state_dict(),
                                "optimizer": None, "ema": None, "config": {"video_model": base.settings}})
    res = train_gesture_branch(base_path, episodes, ae, run_dir=tmp_path / "run", steps=2, progress=False,
                               profile_name="ci", settings={"batch_size": 2, "lr": 1e-2, "ema_decay": None},
                               branch={"tune_unet": True}, cache_dir=None)
    shipped = export_branch(res.checkpoint, tmp_path / "ship" / "checkpoint.pt")
    raw = torch.load(shipped, weights_only=True)["model"]
    assert any(k.startswith("unet.") for k in raw) and any(k.startswith("branch.") for k in raw)
    fresh = tiny_base()
    before = unet_fingerprint(fresh.denoiser.net.unet)
    model = load_gesture_model(shipped, base=fresh)
    assert model.settings["gesture_branch"]["tune_unet"] is True
    assert unet_fingerprint(fresh.denoiser.net.unet) == before          # the base keeps its own UNet
    assert model.unet is not fresh.denoiser.net.unet
    tuned = torch.load(res.checkpoint, weights_only=True)["model"]
    w = "denoiser.net.unet.conv_out.weight"
    assert not torch.equal(tuned[w], fresh.denoiser.net.unet.conv_out.weight)      # it trained
    assert torch.allclose(model.unet.conv_out.weight, tuned[w].float(), atol=1e-3)   # and shipped


def test_the_pointer_reads_the_first_frame_under_this():
    from ttlib.vdm.pointer import PointerToken, this_weights
    from ttlib.vdm.sampling import default_autoencoder

    ae = default_autoencoder()     # the shipped one: the tiny fixture's latents are too blurred to find a square
    images, frames = gesture_clip(HW, (20, 30), (70, 10), (1, 3), num_frames=4)
    gest = gesture_latents(ae, images[None], frames[None], 4)
    a = this_weights(gest)
    assert a.shape == (1, 16, 24) and float(a.sum()) == pytest.approx(1.0, abs=1e-5)
    r, c = divmod(int(a.flatten().argmax()), 24)
    assert abs(r - 7.125) <= 1.5 and abs(c - 4.625) <= 1.5             # "this" (its cell), not "there"
    assert torch.allclose(this_weights(torch.zeros(2, 4, 4, 16, 24)), torch.full((2, 16, 24), 1 / 384))
    ptr = PointerToken(4, 384)
    first = torch.randn(1, 4, 16, 24)
    assert torch.equal(ptr(first, gest), torch.zeros(1, 384))          # zero until trained
    torch.nn.init.normal_(ptr.mlp[-1].weight)
    moved = first.clone()
    moved[:, :, 7, 5] += 5.0                                           # the block under "this" changed
    far = first.clone()
    far[:, :, 2, 20] += 5.0                                            # a block far away changed
    base = ptr(first, gest)
    near_change = float((ptr(moved, gest) - base).abs().max())
    far_change = float((ptr(far, gest) - base).abs().max())
    assert near_change > 0 and far_change < 0.02 * near_change


def test_a_later_tuned_phase_may_add_the_pointer_and_still_names_its_base(episodes, ae, tmp_path):
    from ttlib.train import CHECKPOINT_FORMAT, save_checkpoint

    base = tiny_base()
    base_path = tmp_path / "base.pt"
    save_checkpoint(base_path, {"format": CHECKPOINT_FORMAT, "step": 0, "model": base.state_dict(),
                                "optimizer": None, "ema": None, "config": {"video_model": base.settings}})
    common = dict(progress=False, profile_name="ci", cache_dir=None,
                  settings={"batch_size": 2, "lr": 1e-2, "ema_decay": None})
    first = train_gesture_branch(base_path, episodes, ae, run_dir=tmp_path / "p1", steps=1,
                                 branch={"tune_unet": True}, **common)
    second = train_gesture_branch(base_path, episodes, ae, run_dir=tmp_path / "p2", steps=1,
                                  branch={"tune_unet": True, "pointer": True}, init=first.checkpoint, **common)
    model = load_gesture_model(second.checkpoint, base=tiny_base())      # the base's fingerprint, not the tuned one's
    assert model.branch.pointer is not None and model.settings["gesture_branch"]["pointer"] is True
    with pytest.raises(ValueError, match="only a pointer may be new"):
        train_gesture_branch(base_path, episodes, ae, run_dir=tmp_path / "p3", steps=1,
                             branch={"tune_unet": True, "inputs": "gesture"}, init=first.checkpoint, **common)


def test_a_tuned_copy_can_be_made_after_the_base_has_run_with_gradients():
    base = tiny_base(locator=True)
    x, first, ctx, mask, _ = random_inputs(base)
    base.denoiser.net.unet.requires_grad_(True)
    base.denoiser(x, 1.0, first_latent=first, context=ctx, time_ids=base.time_ids(2), context_mask=mask)
    assert base.denoiser.net.unet.last_locator is not None          # a non-leaf tensor, kept by the UNet
    model = GestureVideoModel(base, BranchConfig(tune_unet=True))
    assert model.unet is not base.denoiser.net.unet
