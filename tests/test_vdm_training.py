"""The video model's clips, loss, stages, checkpoints and sampling (tiny sizes, CPU, seconds)."""
import numpy as np
import pytest
import torch

from ttlib.data.episodes import load_folder, sample_episodes_dir
from ttlib.vdm.autoencoder import AutoencoderConfig, KLAutoencoder
from ttlib.vdm.clips import ClipDataset, clip_indices, may_flip
from ttlib.vdm.model import VideoModel, end_weights, motion_weights, video_loss
from ttlib.vdm.sampling import check_first_frame, generate
from ttlib.vdm.training import init_weights, load_video_model, train_video_stage

TINY_UNET = {"channels": (8, 16), "attention": (False, True), "head_dim": 8}


@pytest.fixture(scope="module")
def episodes():
    return load_folder(sample_episodes_dir(), ood=False, limit=4)


@pytest.fixture(scope="module")
def ae():
    torch.manual_seed(0)
    model = KLAutoencoder(AutoencoderConfig(channels=(8, 16), decoder_blocks=1))
    return model.eval().requires_grad_(False)


def tiny_model(mode="VL"):
    torch.manual_seed(0)
    return VideoModel(unet=TINY_UNET, mode=mode, image_width=(8, 16, 16), num_frames=4)


def test_clip_indices_cover_the_episode():
    idx = clip_indices(77, 8)
    assert idx[0] == 0 and idx[-1] == 76 and len(idx) == 8
    assert torch.all(idx[1:] > idx[:-1])
    g = torch.Generator().manual_seed(0)
    for _ in range(20):
        j = clip_indices(77, 8, jitter=True, generator=g)
        assert j[0] == 0 and j[-1] == 76 and torch.all(j[1:] >= j[:-1])
        assert torch.all((j - idx).abs() <= 6)          # within half a gap (76 / 7 / 2 ~ 5.4)
    with pytest.raises(ValueError, match="too short"):
        clip_indices(5, 8)


def test_prompts_naming_a_side_are_never_flipped():
    assert may_flip("put the red cube behind the blue cylinder")
    assert not may_flip("put the red cube to the left of the blue cylinder")
    assert not may_flip("stack the right magenta cube on top of the grey cube")
    assert may_flip("")   # motion clips have no prompt


def test_clip_dataset_batches(episodes, ae):
    ds = ClipDataset(episodes, ae, num_frames=4, progress=False)
    b = ds.sample(3, torch.Generator().manual_seed(0))
    assert b["latents"].shape == (3, 4, 4, 16, 24)
    assert b["first_frames"].shape == (3, 3, 64, 96) and b["first_frames"].dtype == torch.uint8
    assert b["first_latent"].shape == (3, 4, 16, 24)
    assert len(b["prompts"]) == 3
    # The latent of a clip's first frame is the first frame's own latent (flipped with it).
    c = ds.clip(0, flip=True)
    expect = ae.encode(c["frames"][:1])[0]
    assert torch.allclose(c["latents"][0], expect, atol=2e-2)
    # the same generator gives the same batch
    b2 = ds.sample(3, torch.Generator().manual_seed(0))
    assert torch.equal(b["latents"], b2["latents"])


def test_latent_cache_is_reused_and_keyed_by_the_encoder(tmp_path, episodes, ae):
    from ttlib.vdm.autoencoder import encoder_fingerprint

    ds = ClipDataset(episodes, ae, num_frames=4, progress=False, cache_dir=tmp_path)
    key = encoder_fingerprint(ae)
    files = sorted((tmp_path / key).glob("*.pt"))
    assert len(files) == len(episodes)
    # A second dataset reads the files instead of encoding: the latents are the very same.
    ds2 = ClipDataset(episodes, ae, num_frames=4, progress=False, cache_dir=tmp_path)
    for a, b in zip(ds.latents, ds2.latents):
        assert torch.equal(a, b)
    assert [f.stat().st_mtime_ns for f in files] == [f.stat().st_mtime_ns
                                                     for f in sorted((tmp_path / key).glob("*.pt"))]
    # A decoder change leaves every latent as it was: the cache is read, not remade.
    import copy

    new_decoder = copy.deepcopy(ae)
    with torch.no_grad():
        next(new_decoder.decoder.parameters()).add_(0.01)
    assert encoder_fingerprint(new_decoder) == key
    # Another encoder (one weight changed) never reads the first one's latents.
    other = copy.deepcopy(ae)
    with torch.no_grad():
        next(other.encoder.parameters()).add_(0.01)
    assert encoder_fingerprint(other) != key
    ClipDataset(episodes[:1], other, num_frames=4, progress=False, cache_dir=tmp_path)
    assert len([d for d in tmp_path.iterdir() if d.is_dir()]) == 2


def test_loss_is_finite_and_trains_every_part(episodes, ae):
    ds = ClipDataset(episodes, ae, num_frames=4, progress=False)
    model = tiny_model("VL")
    loss, logs = video_loss(model, ds.sample(2, torch.Generator().manual_seed(1)), cond_dropout=0.0)
    assert torch.isfinite(loss) and loss > 0
    loss.backward()
    enc = model.conditioner.image_encoder.proj.weight.grad
    assert enc is not None and enc.abs().sum() > 0            # the image token learns with the UNet


def test_motion_weights_favour_what_changes_and_keep_the_loss_scale(episodes, ae):
    z = torch.zeros(2, 4, 4, 3, 5)
    z[:, 2:, :, 1, 2] = 2.0                          # one cell changes from frame 2 on
    w = motion_weights(z, 3.0)
    assert w.shape == (2, 4, 1, 3, 5)
    assert torch.allclose(w.mean(dim=(1, 2, 3, 4)), torch.ones(2))
    assert w[0, 3, 0, 1, 2] > 1 > w[0, 3, 0, 0, 0]  # the changed cell counts more, the rest less
    assert torch.equal(motion_weights(z, 0.0), torch.ones_like(w))
    with pytest.raises(ValueError, match=">= 0"):
        motion_weights(z, -1.0)
    ds = ClipDataset(episodes, ae, num_frames=4, progress=False)
    model = tiny_model("VL")
    batch = ds.sample(2, torch.Generator().manual_seed(1))
    torch.manual_seed(0)
    plain, _ = video_loss(model, batch, cond_dropout=0.0)
    torch.manual_seed(0)
    same, _ = video_loss(model, batch, cond_dropout=0.0, motion_weight=0.0)
    torch.manual_seed(0)
    weighted, _ = video_loss(model, batch, cond_dropout=0.0, motion_weight=5.0)
    assert torch.equal(plain, same) and torch.isfinite(weighted) and weighted != plain


def test_end_weights_favour_the_last_frames_and_keep_the_loss_scale(tmp_path, episodes, ae):
    z = torch.zeros(2, 4, 4, 3, 5)
    w = end_weights(z, 3.0)
    assert w.shape == (2, 4, 1, 1, 1)
    assert torch.allclose(w.mean(dim=1), torch.ones(2, 1, 1, 1))
    assert torch.all(w[:, 1:] > w[:, :-1])                          # each frame more than the last
    assert torch.allclose(w[:, -1] / w[:, 0], torch.full_like(w[:, 0], 4.0))   # 1 + strength
    assert torch.equal(end_weights(z, 0.0), torch.ones_like(w))
    with pytest.raises(ValueError, match=">= 0"):
        end_weights(z, -1.0)
    with pytest.raises(ValueError, match=r"\(B, T, C, h, w\)"):
        end_weights(z[0], 1.0)
    ds = ClipDataset(episodes, ae, num_frames=4, progress=False)
    model = tiny_model("VL")
    batch = ds.sample(2, torch.Generator().manual_seed(1))
    losses = {}
    for name, kw in {"plain": {}, "zero": {"end_weight": 0.0}, "end": {"end_weight": 3.0},
                     "both": {"end_weight": 3.0, "motion_weight": 5.0}}.items():
        torch.manual_seed(0)
        losses[name] = video_loss(model, batch, cond_dropout=0.0, **kw)[0]
    assert torch.equal(losses["plain"], losses["zero"])
    assert torch.isfinite(losses["end"]) and losses["end"] != losses["plain"]
    assert losses["both"] != losses["end"]
    # the setting reaches the loss through train_video_stage and is kept with the checkpoint
    res = train_video_stage("stage1", episodes, ae, mode="VL", profile_name="ci", progress=False,
                            run_dir=tmp_path / "run", cache_dir=None,
                            settings={"steps": 2, "end_weight": 3.0})
    assert len(res.losses) == 2 and all(np.isfinite(res.losses))
    assert torch.load(res.checkpoint, weights_only=False)["config"]["end_weight"] == 3.0


def test_stage0_weights_start_stage1(tmp_path, episodes, ae, monkeypatch):
    monkeypatch.setenv("TT_PROFILE", "ci")
    r0 = train_video_stage("stage0", episodes, ae, run_dir=tmp_path / "s0", steps=2, progress=False)
    stored = torch.load(r0.checkpoint, weights_only=False)["config"]
    assert stored["video_model"]["mode"] == "V" and stored["stage"] == "stage0"
    vl = VideoModel.from_profile("VL")
    init_weights(vl, r0.checkpoint)
    base = load_video_model(r0.checkpoint)
    for (k, a), b in zip(vl.state_dict().items(), base.state_dict().values()):
        assert torch.equal(a, b), k
    with pytest.raises(ValueError, match="another video-model configuration"):
        load_video_model(r0.checkpoint, expect={"mode": "VL"})
    with pytest.raises(ValueError, match="stage"):
        train_video_stage("stage2", episodes, ae)


def test_generate_returns_a_plan_that_starts_at_the_frame(episodes, ae):
    model = tiny_model("VL").eval()
    ep = episodes[0]
    video = generate(ep.frames[0], ep.prompt, steps=2, seed=3, model=model, autoencoder=ae)
    assert video.shape == (4, 64, 96, 3) and video.dtype == np.uint8
    assert np.array_equal(video[0], ep.frames[0])
    again = generate(ep.frames[0], ep.prompt, steps=2, seed=3, model=model, autoencoder=ae)
    assert np.array_equal(video, again)                       # seeded


def test_generate_refuses_bad_input(episodes, ae):
    model = tiny_model("VL").eval()
    frame = episodes[0].frames[0]
    with pytest.raises(ValueError, match="uint8"):
        generate(frame.astype(np.float32), "put it there", model=model, autoencoder=ae)
    with pytest.raises(ValueError, match=r"\(64, 96, 3\)"):
        generate(frame[:32], "put it there", model=model, autoencoder=ae)
    with pytest.raises(ValueError, match="non-empty prompt"):
        generate(frame, "  ", model=model, autoencoder=ae)
    with pytest.raises(ValueError, match="gesture"):
        generate(frame, "put it there", model=model, autoencoder=ae, gesture=((1, 2), (3, 4)))
    assert check_first_frame(frame, (64, 96)).shape == (1, 3, 64, 96)


def test_guidance_drop_changes_only_the_unconditional_branch(episodes, ae):
    model = tiny_model("VL").eval()
    ep = episodes[0]
    run = lambda g, drop: generate(ep.frames[0], ep.prompt, steps=2, seed=1, model=model,  # noqa: E731
                                   autoencoder=ae, guidance=g, guidance_drop=drop,
                                   return_latents=True)[1]
    # scale 1 is the conditional branch alone (u + 1 * (c - u), up to rounding), whatever u lacks
    a, b = run((1.0, 1.0), "all"), run((1.0, 1.0), "context")
    assert (a - b).abs().max() <= 1e-4 * a.abs().max()
    # with guidance, keeping the first-frame latent in the other branch changes the plan
    a, b = run((3.0, 3.0), "all"), run((3.0, 3.0), "context")
    assert (a - b).abs().max() > 0.1 * a.abs().max()
    with pytest.raises(ValueError, match="guidance_drop"):
        run((1.0, 3.0), "text")


def test_vision_only_model_ignores_the_prompt(episodes, ae):
    model = tiny_model("V").eval()
    frame = episodes[0].frames[0]
    a = generate(frame, None, steps=2, model=model, autoencoder=ae)
    b = generate(frame, "anything at all", steps=2, model=model, autoencoder=ae)
    assert np.array_equal(a, b)


def test_residual_target_diffuses_the_change_from_the_first_frame(episodes, ae):
    ds = ClipDataset(episodes, ae, num_frames=4, progress=False)
    batch = ds.sample(2, torch.Generator().manual_seed(0))
    assert tiny_model("VL").target == "latents"                # SVD's, the profiles' default
    model = VideoModel(unet=TINY_UNET, image_width=(8, 16, 16), num_frames=4, target="residual")
    r = model.to_target(batch["latents"])
    assert torch.equal(r[:, 0], torch.zeros_like(r[:, 0]))     # frame 0 never changes from itself
    back = model.from_target(r, batch["latents"][:, 0])
    torch.testing.assert_close(back, batch["latents"])
    latents_model = VideoModel(unet=TINY_UNET, image_width=(8, 16, 16), num_frames=4, target="latents")
    assert torch.equal(latents_model.to_target(batch["latents"]), batch["latents"])
    with pytest.raises(ValueError, match="target"):
        VideoModel(unet=TINY_UNET, target="difference")


def test_the_target_is_stored_only_when_it_is_not_svds():
    # A latent model's settings are those of checkpoints saved before `target` existed, so they
    # still match; a residual model's say so, and load back as one.
    assert "target" not in tiny_model("V").settings
    settings = VideoModel(unet=TINY_UNET, image_width=(8, 16, 16), num_frames=4, target="residual").settings
    assert VideoModel.from_settings(settings).target == "residual"


def test_a_residual_plan_keeps_a_static_scene_where_the_model_predicts_no_change(episodes, ae):
    # A denoiser that always answers "no change" must give back the first frame's latent in every
    # frame: the static scene is exact by construction, whatever the UNet has (not) learned.
    model = VideoModel(unet=TINY_UNET, mode="V", image_width=(8, 16, 16), num_frames=4,
                       target="residual").eval()
    model.denoise = lambda x, sigma, *rest: torch.zeros_like(x)
    frame = episodes[0].frames[0]
    _, latents = generate(frame, None, steps=3, model=model, autoencoder=ae, return_latents=True)
    z0 = ae.encode(torch.from_numpy(frame).permute(2, 0, 1)[None])
    for t in range(latents.shape[1]):
        torch.testing.assert_close(latents[0, t], z0[0], atol=1e-4, rtol=0)


def test_keep_still_decodes_the_same_latents_with_the_first_frame_where_nothing_moved(episodes, ae):
    from ttlib.vdm.sampling import still_settings
    from ttlib.vdm.still import keep_still

    model = tiny_model("VL").eval()
    ep = episodes[0]
    run = lambda k: generate(ep.frames[0], ep.prompt, steps=2, seed=1, model=model,  # noqa: E731
                             autoencoder=ae, keep_still=k, return_latents=True)
    plain, z = run(False)
    kept, z_kept = run({"kappa": 1e5, "tau": 0.1})   # a huge kappa calls every cell still
    assert torch.equal(z, z_kept)                     # the sampler's latents are the same
    assert not np.array_equal(plain[1:], kept[1:])
    first = check_first_frame(ep.frames[0], (64, 96))
    from ttlib.vdm.sampling import decode_plan   # what bench vdm decodes the plain plans with
    assert np.array_equal(decode_plan(z, first, ae, None), plain)
    assert np.array_equal(decode_plan(z, first, ae, {"kappa": 1e5, "tau": 0.1}), kept)
    with torch.no_grad():
        z0 = ae.encode(first)
        drifted = z0.repeat(4, 1, 1, 1) + 0.05 * torch.randn(4, *z0.shape[1:])   # a still plan
        x = keep_still(drifted, first, ae, kappa=0.5, tau=0.1)
        x0 = first.float() / 127.5 - 1
        assert (ae.decode(drifted) - x0).abs().max() > 0.1   # decoded plainly: not the live frame
    # every cell snapped: each frame decodes as the first frame, whose lost detail comes back
    assert (x - x0).abs().max() < 0.02
    assert still_settings(0.4) == {"kappa": 0.4, "tau": 0.1}
    assert still_settings(False) is None
    for bad in (True, -1.0, {"tau": 0.1}, {"kappa": 0.5, "sigma": 1}, "yes"):
        with pytest.raises(ValueError, match="keep_still"):
            still_settings(bad)


def test_churn_adds_fresh_noise_only_when_asked(episodes, ae):
    from ttlib.vdm.sampling import churn_settings

    model = tiny_model("VL").eval()
    ep = episodes[0]
    run = lambda c, seed=1: generate(ep.frames[0], ep.prompt, steps=3, seed=seed, model=model,  # noqa: E731
                                     autoencoder=ae, keep_still=False, churn=c, return_latents=True)[1]
    plain = run(0)
    assert torch.equal(plain, run(False))            # 0 and False: the deterministic sampler
    churned = run({"s_churn": 10.0, "s_tmin": 0.0, "s_tmax": 1e3})
    assert not torch.equal(plain, churned)           # fresh noise at every step
    assert torch.equal(churned, run({"s_churn": 10.0, "s_tmin": 0.0, "s_tmax": 1e3}))   # seeded
    assert churn_settings(3) == {"s_churn": 3.0, "s_tmin": 0.05, "s_tmax": 50.0, "s_noise": 1.0}
    assert churn_settings(False) == {}
    for bad in (True, -1.0, {"s_tmin": 0.1}, {"s_churn": 1, "rho": 7}, "lots", {"s_churn": 1, "s_tmin": 9, "s_tmax": 1}):
        with pytest.raises(ValueError, match="churn"):
            churn_settings(bad)
