"""The locator head of the video UNet (ttlib.vdm.locator): its targets, its loss, and its training."""
import pytest
import torch

from ttlib.data.episodes import load_folder, sample_episodes_dir
from ttlib.eval.alignment import intent_of
from ttlib.vdm.autoencoder import AutoencoderConfig, KLAutoencoder
from ttlib.vdm.clips import ClipDataset, block_track
from ttlib.vdm.locator import (flip_points, locator_loss, pixel_to_cell, point_maps, predicted_cells,
                               target_maps)
from ttlib.vdm.model import VideoModel, block_weights, contrast_emphasis, video_loss
from ttlib.vdm.training import init_weights, load_video_model, train_video_stage
from ttlib.train import load_checkpoint
from ttlib.vdm.unet import UNetConfig

TINY = {"channels": (8, 16), "attention": (False, True), "head_dim": 8}


@pytest.fixture(scope="module")
def episodes():
    return load_folder(sample_episodes_dir(), ood=False, limit=3)


@pytest.fixture(scope="module")
def ae():
    torch.manual_seed(0)
    return KLAutoencoder(AutoencoderConfig(channels=(8, 16), decoder_blocks=1)).eval().requires_grad_(False)


def tiny(locator=True):
    torch.manual_seed(0)
    return VideoModel(unet={**TINY, "locator": locator}, mode="VL", image_width=(8, 16, 16), num_frames=4)


def test_targets_peak_at_the_points_cell_and_sum_to_one():
    pts = torch.tensor([[[10.0, 20.0], [50.0, 40.0]]])        # (x, y) pixels of a 64 x 96 frame
    q = target_maps(pts, (64, 96), (16, 24))
    assert q.shape == (1, 2, 16 * 24)
    assert torch.allclose(q.sum(-1), torch.ones(1, 2))
    cells = predicted_cells(q.log(), (16, 24))[0].tolist()
    expect = [[round(v) for v in pixel_to_cell(p, (64, 96), (16, 24))] for p in pts[0].tolist()]
    assert cells == expect == [[5, 2], [10, 12]]
    with pytest.raises(ValueError, match="pick and goal"):
        target_maps(torch.zeros(1, 2), (64, 96), (16, 24))


def test_loss_is_lowest_at_the_target_and_skips_dropped_clips():
    q = target_maps(torch.tensor([[[10.0, 20.0], [50.0, 40.0]]] * 2), (64, 96), (16, 24))
    right, wrong = 10 * q, 10 * q.roll(5, -1)
    assert locator_loss(right, q) < locator_loss(wrong, q)
    mixed = torch.stack([right[0], wrong[1]])
    kept = locator_loss(mixed, q, keep=torch.tensor([True, False]))
    assert torch.isclose(kept, locator_loss(right[:1], q[:1]))


def test_flipped_points_follow_the_flipped_frames():
    pts = torch.tensor([[[10.0, 20.0], [50.0, 40.0]], [[10.0, 20.0], [50.0, 40.0]]])
    out = flip_points(pts, torch.tensor([False, True]), 96)
    assert out[0].tolist() == pts[0].tolist()
    assert out[1, :, 0].tolist() == [85.0, 45.0] and out[1, :, 1].tolist() == [20.0, 40.0]


def test_clip_points_are_the_intent(episodes, ae):
    ds = ClipDataset(episodes, ae, num_frames=4, progress=False, points=True, flip_p=0.0)
    b = ds.sample(2, torch.Generator().manual_seed(0))
    assert b["points"].shape == (2, 2, 2)
    intents = {tuple(intent_of(ep).pick_px) for ep in episodes}
    assert all(tuple(p) in {tuple(torch.tensor(i).float().tolist()) for i in intents}
               for p in b["points"][:, 0].tolist())
    flipped = ClipDataset(episodes, ae, num_frames=4, progress=False, points=True, flip_p=1.0)
    bf = flipped.sample(2, torch.Generator().manual_seed(0))
    for p, f, fl in zip(b["points"], bf["points"], bf["flipped"]):
        if fl:   # the same episodes are drawn: a flipped clip's x is mirrored
            assert torch.allclose(f[:, 0], 95 - p[:, 0]) and torch.allclose(f[:, 1], p[:, 1])


def test_the_locator_loss_trains_the_shared_features(episodes, ae):
    model = tiny()
    ds = ClipDataset(episodes, ae, num_frames=4, progress=False, points=True)
    batch = ds.sample(2, torch.Generator().manual_seed(0))
    torch.manual_seed(0)
    loss, info = video_loss(model, batch, cond_dropout=0.0, locator_weight=1.0)
    assert "locator_loss" in info and info["locator_loss"] > 0
    loss.backward()
    unet = model.denoiser.net.unet
    assert unet.last_locator.shape == (2, 2, 16 * 24)
    assert unet.locator.net[-1].weight.grad.abs().sum() > 0
    # its gradient reaches the layers that read the prompt
    attn_grads = [p.grad for n, p in unet.named_parameters() if "attn" in n and p.grad is not None]
    assert attn_grads and any(g.abs().sum() > 0 for g in attn_grads)
    with pytest.raises(ValueError, match="locator=True"):
        video_loss(tiny(locator=False), batch, locator_weight=1.0)


def test_settings_and_loading(tmp_path, episodes, ae):
    assert "locator" not in UNetConfig().to_dict()          # older checkpoints' settings still match
    assert UNetConfig(locator=True).to_dict()["locator"] is True
    model = tiny()
    init_weights(model, tiny(locator=False))                  # a model without the head starts one
    init_weights(tiny(locator=False), model)                  # and one with it can start a model without
    with pytest.raises(ValueError, match="locator"):
        train_video_stage("stage1", episodes, ae, mode="VL", profile_name="ci", progress=False,
                          settings={"steps": 1, "locator_weight": 1.0})
    res = train_video_stage("stage1", episodes, ae, mode="VL", profile_name="ci", progress=False,
                            run_dir=tmp_path / "run", cache_dir=None, unet={"locator": True},
                            settings={"steps": 2, "locator_weight": 1.0})
    assert len(res.metrics["locator_loss"]) == 2
    loaded = load_video_model(res.checkpoint)
    assert loaded.denoiser.net.unet.locator is not None


def test_locator_clips_stay_out_of_the_diffusion_loss(episodes, ae):
    model = tiny()
    ds = ClipDataset(episodes, ae, num_frames=4, progress=False, points=True)
    batch = ds.sample(3, torch.Generator().manual_seed(0))
    changed = {**batch, "latents": batch["latents"].clone()}
    changed["latents"][-1] += 5.0                               # only the locator's clip differs

    def diffusion_part(b):
        torch.manual_seed(1)
        loss, info = video_loss(model, b, cond_dropout=0.1, locator_weight=0.5, locator_clips=1)
        return float(loss.detach()) - 0.5 * info["locator_loss"], info["locator_loss"]

    (d1, l1), (d2, l2) = diffusion_part(batch), diffusion_part(changed)
    assert abs(d1 - d2) < 1e-5 and l1 != l2
    with pytest.raises(ValueError, match="locator_clips"):
        video_loss(model, batch, locator_weight=0.5, locator_clips=3)


# -- the track: the pick map on every frame ---------------------------------------------------
def test_the_track_starts_at_the_intent_and_follows_the_clip(episodes, ae):
    for ep in episodes:
        track = block_track(ep)
        assert track.shape == (len(ep.frames), 2)
        assert torch.allclose(track[0], torch.tensor(intent_of(ep).pick_px, dtype=torch.float32))
        assert (track[-1] - track[0]).norm() > 3.0             # the picked block was carried
    ds = ClipDataset(episodes, ae, num_frames=4, progress=False, points=True, flip_p=0.0)
    b = ds.sample(2, torch.Generator().manual_seed(0))
    assert b["track"].shape == (2, 4, 2)
    assert torch.allclose(b["track"][:, 0], b["points"][:, 0])  # frame 0 of a clip is the episode's
    n = len(episodes[0].scene["blocks"])
    assert b["blocks"].shape == (2, 4, n, 2)
    assert any(torch.allclose(b["blocks"][0, :, i], b["track"][0]) for i in range(n))  # one is the named
    flipped = ClipDataset(episodes, ae, num_frames=4, progress=False, points=True, flip_p=1.0)
    bf = flipped.sample(2, torch.Generator().manual_seed(0))
    for t, f, fl in zip(b["track"], bf["track"], bf["flipped"]):
        if fl:
            assert torch.allclose(f[:, 0], 95 - t[:, 0]) and torch.allclose(f[:, 1], t[:, 1])
    for t, f, fl in zip(b["blocks"], bf["blocks"], bf["flipped"]):
        if fl:
            assert torch.allclose(f[..., 0], 95 - t[..., 0]) and torch.allclose(f[..., 1], t[..., 1])


def test_point_maps_take_any_number_of_points():
    pts = torch.tensor([[[10.0, 20.0], [50.0, 40.0], [90.0, 60.0]]])
    q = point_maps(pts, (64, 96), (16, 24))
    assert q.shape == (1, 3, 16 * 24) and torch.allclose(q.sum(-1), torch.ones(1, 3))
    assert torch.allclose(q[:, :2], target_maps(pts[:, :2], (64, 96), (16, 24)))
    with pytest.raises(ValueError, match=r"\(B, K, 2\)"):
        point_maps(torch.zeros(3, 2), (64, 96), (16, 24))


def test_the_track_loss_trains_the_head_on_every_frame(episodes, ae):
    model = tiny()
    ds = ClipDataset(episodes, ae, num_frames=4, progress=False, points=True)
    batch = ds.sample(3, torch.Generator().manual_seed(0))
    torch.manual_seed(0)
    loss, info = video_loss(model, batch, cond_dropout=0.0, locator_weight=0.5, locator_clips=1,
                            track_weight=1.0)
    unet = model.denoiser.net.unet
    assert unet.last_track.shape == (3, 4, 16 * 24)
    # the track's frame 0 is the pick map
    assert torch.allclose(unet.last_track[:, 0], unet.last_locator[:, 0], atol=1e-5)
    assert info["track_loss"] > 0
    loss.backward()
    assert unet.locator.net[-1].weight.grad.abs().sum() > 0
    # the track alone, without the points' loss, still reads the locator's clips only
    _, alone = video_loss(model, batch, cond_dropout=0.0, locator_clips=1, track_weight=1.0)
    assert "track_loss" in alone and "locator_loss" not in alone
    with pytest.raises(ValueError, match="locator=True"):
        video_loss(tiny(locator=False), batch, track_weight=1.0)
    with pytest.raises(ValueError, match="track_weight"):
        train_video_stage("stage1", episodes, ae, mode="VL", profile_name="ci", progress=False,
                          settings={"steps": 1, "track_weight": 1.0})


# -- the block weights: the diffusion loss on the named block's cells -------------------------
def test_block_weights_favour_the_named_block_and_keep_the_loss_scale():
    # a block that starts at cell (2, 3) and ends at cell (12, 20) of a 16 x 24 latent
    track = torch.tensor([[[14.0, 10.0], [40.0, 30.0], [82.0, 50.0]]])   # pixels (x, y), 3 frames
    w = block_weights(track, (64, 96), (16, 24), 8.0)
    assert w.shape == (1, 3, 1, 16, 24)
    assert torch.allclose(w.mean(dim=(1, 2, 3, 4)), torch.ones(1))
    r0, c0 = (int(round(v)) for v in pixel_to_cell(track[0, 0], (64, 96), (16, 24)))
    r2, c2 = (int(round(v)) for v in pixel_to_cell(track[0, 2], (64, 96), (16, 24)))
    assert w[0, 2, 0, r2, c2] > 1 > w[0, 2, 0, 8, 0]         # where it is now counts more
    assert w[0, 2, 0, r0, c0] > 1                             # and the hole it left
    assert w[0, 0, 0, r2, c2] < 1                             # its goal, before it gets there, does not
    assert torch.equal(block_weights(track, (64, 96), (16, 24), 0.0), torch.ones_like(w))
    with pytest.raises(ValueError, match=">= 0"):
        block_weights(track, (64, 96), (16, 24), -1.0)
    with pytest.raises(ValueError, match=r"\(B, T, 2\)"):
        block_weights(track[0], (64, 96), (16, 24), 1.0)
    # with every block: one that stays at (row 12, column 2) counts in every frame too
    still = torch.tensor([[10.0, 50.0]]).expand(3, 2)[None]
    both = block_weights(torch.stack([track, still], 2), (64, 96), (16, 24), 8.0)
    assert torch.allclose(both.mean(dim=(1, 2, 3, 4)), torch.ones(1))
    assert both[0, 0, 0, 12, 2] > 1 > w[0, 0, 0, 12, 2]
    assert torch.allclose(block_weights(track[:, :, None], (64, 96), (16, 24), 8.0), w)


def test_the_block_weight_changes_the_diffusion_loss_and_needs_the_track(episodes, ae):
    model = tiny(locator=False)
    ds = ClipDataset(episodes, ae, num_frames=4, progress=False, points=True)
    batch = ds.sample(2, torch.Generator().manual_seed(0))
    losses = {}
    for name, kw in {"plain": {}, "zero": {"block_weight": 0.0}, "block": {"block_weight": 8.0},
                     "both": {"block_weight": 8.0, "motion_weight": 4.0}}.items():
        torch.manual_seed(0)
        losses[name] = video_loss(model, batch, cond_dropout=0.0, **kw)[0]
    assert torch.equal(losses["plain"], losses["zero"])
    assert torch.isfinite(losses["block"]) and losses["block"] != losses["plain"]
    assert losses["both"] != losses["block"]
    torch.manual_seed(0)
    every = video_loss(model, batch, cond_dropout=0.0, block_weight=8.0, block_weight_all=True)[0]
    assert torch.isfinite(every) and every != losses["block"]
    no_track = {k: v for k, v in batch.items() if k not in ("track", "blocks")}
    with pytest.raises(ValueError, match="track"):
        video_loss(model, no_track, block_weight=8.0)
    with pytest.raises(ValueError, match="blocks"):
        video_loss(model, no_track, block_weight=8.0, block_weight_all=True)


def test_train_video_stage_takes_the_block_weight(tmp_path, episodes, ae):
    # no locator head needed: the block weights read the clips' track, not the head
    res = train_video_stage("stage1", episodes, ae, mode="VL", profile_name="ci", progress=False,
                            run_dir=tmp_path / "run", cache_dir=None,
                            settings={"steps": 2, "block_weight": 8.0, "block_weight_all": True})
    assert len(res.losses) == 2 and all(torch.isfinite(torch.tensor(res.losses)))
    stored = load_checkpoint(res.checkpoint)["config"]
    assert stored["block_weight"] == 8.0 and stored["block_weight_all"] is True
    assert "block_contrast" not in stored      # recorded only when on, so older runs still resume


# -- the contrast emphasis: a faint block costs the loss as much as a bright one ----------------
def _table_with_blocks():
    """A 16 x 24 latent of table (all 1) with a bright block (5 away) at cell (4, 4) and a faint one
    (2 away) at cell (10, 16); their start pixels in a 64 x 96 frame (cell centre: 4 c + 1.5)."""
    z = torch.ones(1, 4, 16, 24)
    z[0, :, 4, 4] += 2.5          # || (2.5, 2.5, 2.5, 2.5) || = 5
    z[0, :, 10, 16] += 1.0        # 2
    starts = torch.tensor([[[4 * 4 + 1.5, 4 * 4 + 1.5], [16 * 4 + 1.5, 10 * 4 + 1.5]]])
    return z, starts


def test_contrast_emphasis_boosts_the_faint_block_by_the_squared_ratio():
    z, starts = _table_with_blocks()
    f = contrast_emphasis(z, starts, (64, 96))
    assert f.shape == (1, 2)
    assert f[0, 0] == 1.0                                     # the bright block keeps its weight
    assert torch.isclose(f[0, 1], torch.tensor((3.5 / 2.0) ** 2))   # (mean contrast / its own)^2
    assert contrast_emphasis(z, starts, (64, 96), max_boost=2.0)[0, 1] == 2.0   # and no more than this
    same = contrast_emphasis(z, starts[:, :1].expand(1, 2, 2), (64, 96))
    assert torch.equal(same, torch.ones(1, 2))                # two alike blocks: nothing changes
    with pytest.raises(ValueError, match=r"\(B, N, 2\)"):
        contrast_emphasis(z, starts[0], (64, 96))
    with pytest.raises(ValueError, match=">= 1"):
        contrast_emphasis(z, starts, (64, 96), max_boost=0.5)


def test_block_weights_take_the_emphasis_per_block():
    z, starts = _table_with_blocks()
    track = starts[:, None].expand(1, 3, 2, 2)                # both blocks stay, 3 frames
    plain = block_weights(track, (64, 96), (16, 24), 8.0)
    boosted = block_weights(track, (64, 96), (16, 24), 8.0, emphasis=contrast_emphasis(z, starts, (64, 96)))
    assert torch.allclose(boosted.mean(dim=(1, 2, 3, 4)), torch.ones(1))
    # the faint block's cell gains against the bright one's
    assert boosted[0, 0, 0, 10, 16] / boosted[0, 0, 0, 4, 4] > plain[0, 0, 0, 10, 16] / plain[0, 0, 0, 4, 4]
    with pytest.raises(ValueError, match="one factor a block"):
        block_weights(track, (64, 96), (16, 24), 8.0, emphasis=torch.ones(1, 3))


def test_the_contrast_needs_every_block_and_is_recorded(tmp_path, episodes, ae):
    model = tiny(locator=False)
    ds = ClipDataset(episodes, ae, num_frames=4, progress=False, points=True)
    batch = ds.sample(2, torch.Generator().manual_seed(0))
    with pytest.raises(ValueError, match="block_weight_all"):
        video_loss(model, batch, block_weight=8.0, block_contrast=True)
    torch.manual_seed(0)
    loss = video_loss(model, batch, cond_dropout=0.0, block_weight=8.0, block_weight_all=True,
                      block_contrast=True)[0]
    assert torch.isfinite(loss)
    res = train_video_stage("stage1", episodes, ae, mode="VL", profile_name="ci", progress=False,
                            run_dir=tmp_path / "run", cache_dir=None,
                            settings={"steps": 1, "block_weight": 8.0, "block_weight_all": True,
                                      "block_contrast": True})
    assert load_checkpoint(res.checkpoint)["config"]["block_contrast"] is True


def test_faint_pick_weights_draw_the_faint_named_blocks_more_often(episodes, ae):
    ds = ClipDataset(episodes, ae, num_frames=4, progress=False, points=True)
    w = ds.faint_pick_weights(2.0)
    assert w.shape == (len(episodes),) and bool((w >= 1).all()) and bool((w <= 16).all())
    assert torch.equal(ds.faint_pick_weights(0.0), torch.ones(len(episodes)))
    # the weights decide which episodes a batch draws: all of it from the one weighted episode
    ds.episode_weights = torch.tensor([0.0, 1.0, 0.0])
    batch = ds.sample(6, torch.Generator().manual_seed(0))
    assert batch["prompts"] == [episodes[1].prompt] * 6
    with pytest.raises(ValueError, match="points=True"):
        ClipDataset(episodes, ae, num_frames=4, progress=False).faint_pick_weights()
    with pytest.raises(ValueError, match=">= 0"):
        ds.faint_pick_weights(-1.0)


def test_train_video_stage_records_the_faint_oversampling(tmp_path, episodes, ae):
    res = train_video_stage("stage1", episodes, ae, mode="VL", profile_name="ci", progress=False,
                            run_dir=tmp_path / "run", cache_dir=None,
                            settings={"steps": 1, "faint_oversample": 2.0})
    assert load_checkpoint(res.checkpoint)["config"]["faint_oversample"] == 2.0


def test_twin_pick_weights_draw_the_clips_only_the_shape_word_grounds(episodes, ae):
    """A clip whose named block shares its colour with another block of the scene gets the factor."""
    from ttlib.sim.scene import Scene
    from ttlib.sim.tasks import colour_twin

    ds = ClipDataset(episodes, ae, num_frames=4, progress=False, points=True)
    has_twin = [colour_twin(Scene.from_dict(ep.scene), ep.task["pick"]) is not None for ep in episodes]
    assert torch.equal(ds.twin_pick_weights(3.0), torch.tensor([3.0 if t else 1.0 for t in has_twin]))
    with pytest.raises(ValueError, match="points=True"):
        ClipDataset(episodes, ae, num_frames=4, progress=False).twin_pick_weights()
    with pytest.raises(ValueError, match="> 0"):
        ds.twin_pick_weights(0.0)


def test_train_video_stage_multiplies_the_twin_and_faint_weights(tmp_path, episodes, ae, monkeypatch):
    seen = {}
    real = ClipDataset.sample

    def spy(self, n, g=None):
        seen["weights"] = self.episode_weights
        return real(self, n, g)

    monkeypatch.setattr(ClipDataset, "sample", spy)
    res = train_video_stage("stage1", episodes, ae, mode="VL", profile_name="ci", progress=False,
                            run_dir=tmp_path / "run", cache_dir=None,
                            settings={"steps": 1, "faint_oversample": 2.0, "twin_oversample": 3.0})
    assert load_checkpoint(res.checkpoint)["config"]["twin_oversample"] == 3.0
    ds = ClipDataset(episodes, ae, num_frames=4, progress=False, points=True)
    assert torch.allclose(seen["weights"], ds.faint_pick_weights(2.0) * ds.twin_pick_weights(3.0))
