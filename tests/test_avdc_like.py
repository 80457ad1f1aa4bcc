"""The AVDC-like baseline (ttlib.vdm.pixel): the pixel codec, a few real training steps in the ci
profile, plans at the camera's size, its checkpoint (a latent one refused), the ``avdc-like``
rollout method and its missing-checkpoint message."""
import math
import shutil
import types

import numpy as np
import pytest
import torch

from ttlib import config
from ttlib.eval import rollout
from ttlib.vdm.pixel import (CODEC_KEY, PixelCodec, PixelCodecConfig, load_avdc_like,
                             train_avdc_like, unet_channels)

TEST_SEED = config.seed_range("test")[0]

pytestmark = pytest.mark.usefixtures("one_torch_thread")


def smooth_image(hw) -> torch.Tensor:
    """(3, H, W) uint8: a slow wave per colour, nothing finer than a few pixels."""
    h, w = hw
    v, u = torch.meshgrid(torch.arange(h).float(), torch.arange(w).float(), indexing="ij")
    img = torch.stack([0.5 + 0.4 * torch.sin(2 * math.pi * (u / w + k / 3)) * torch.cos(math.pi * v / h)
                       for k in range(3)])
    return (img * 255).round().to(torch.uint8)


# -- the codec ------------------------------------------------------------------------------------
def test_the_codec_averages_to_the_video_grid_and_upsamples_back():
    cfg = PixelCodecConfig.from_profile("ci")
    assert cfg.image_hw == tuple(config.profile("ci").sim.image_hw)
    assert cfg.latent_hw == tuple(config.profile("ci").vdm.latent_hw)
    codec = PixelCodec(cfg, scale_factor=3.0)
    img = smooth_image(cfg.image_hw)
    z = codec.encode(img[None])
    assert z.shape == (1, 3, *cfg.latent_hw) and z.dtype == torch.float32
    assert z.abs().max() <= 3.0 + 1e-5                     # [-1, 1] times the scale
    x = codec.decode(z)
    assert x.shape == (1, 3, *cfg.image_hw) and x.min() >= -1 and x.max() <= 1
    err = ((x + 1) / 2 - img[None].float() / 255).abs()
    assert err.mean() < 0.01 and err.max() < 0.06          # a smooth image survives the round trip
    video = img.expand(2, 5, 3, *cfg.image_hw)             # any leading dimensions, as the autoencoder
    assert codec.encode(video).shape == (2, 5, 3, *cfg.latent_hw)
    assert torch.allclose(codec.encode(img[None].float() / 255), z, atol=1e-5)   # [0, 1] floats too
    with pytest.raises(ValueError, match=r"latents must be \(\.\.\., 3, 16, 24\)"):
        codec.decode(torch.zeros(1, 4, *cfg.latent_hw))


def test_the_codec_measures_its_scale_adds_noise_augmentation_and_rebuilds_from_its_dict():
    from ttlib.data.episodes import load_folder, sample_episodes_dir
    from ttlib.vdm.training import episode_frames

    frames = episode_frames(load_folder(sample_episodes_dir(), ood=False, limit=2), 8)
    codec = PixelCodec(PixelCodecConfig.from_profile("ci"))
    scale = codec.measure_scale(frames)
    assert scale > 1 and codec.encode(frames).std() == pytest.approx(1.0, abs=1e-3)   # unit variance
    noisy = codec.encode(frames[:2], noise_aug_strength=0.1, generator=torch.Generator().manual_seed(3))
    same = codec.encode(frames[:2], noise_aug_strength=0.1, generator=torch.Generator().manual_seed(3))
    assert torch.equal(noisy, same)                                        # the noise follows the seed
    assert not torch.equal(noisy, codec.encode(frames[:2]))
    again = PixelCodec.from_dict(codec.to_dict())
    assert torch.equal(again.encode(frames[:2]), codec.encode(frames[:2]))
    assert codec.to(torch.float64).scale_factor.dtype == torch.float64   # moves as a module does
    assert list(codec.parameters()) == []                                  # nothing to train
    with pytest.raises(ValueError, match="whole multiple"):
        PixelCodecConfig(image_hw=(64, 96), latent_hw=(15, 24))


# -- training, checkpoints, plans -----------------------------------------------------------------
@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    """The ci profile's budget, in two calls: 2 steps, then resumed to the profile's steps."""
    from ttlib.data.episodes import load_folder, sample_episodes_dir

    torch.set_num_threads(1)
    run = tmp_path_factory.mktemp("avdc_run")
    eps = load_folder(sample_episodes_dir(), ood=False, limit=4)
    first = train_avdc_like(eps, run_dir=run, steps=2, profile_name="ci", progress=False)
    res = train_avdc_like(eps, run_dir=run, profile_name="ci", progress=False)
    return types.SimpleNamespace(first=first, res=res, episodes=eps)


def test_a_few_real_steps_train_resume_and_record_the_codec(trained):
    from ttlib.train import load_checkpoint

    steps = config.profile_dict("ci")["vdm"]["avdc_like"]["steps"]
    res = trained.res
    assert trained.first.steps_done == 2 and res.resumed_from == 2 and res.steps_done == steps
    assert len(res.losses) == steps and all(np.isfinite(res.losses))
    stored = load_checkpoint(res.checkpoint)["config"]
    assert stored["stage"] == "avdc_like" and stored[CODEC_KEY]["scale_factor"] > 1
    assert stored["video_model"]["mode"] == "VL"
    assert {k: stored["video_model"]["unet"][k] for k in ("in_channels", "out_channels")} == \
        {"in_channels": 6, "out_channels": 3}


def test_the_checkpoint_loads_back_and_generates_plans_at_the_camera_size(trained):
    from ttlib.vdm.sampling import generate

    model, codec = load_avdc_like(trained.res.checkpoint)
    assert isinstance(codec, PixelCodec) and not model.training
    assert unet_channels(codec) == {"in_channels": 6, "out_channels": 3}
    ep = trained.episodes[0]
    first = np.asarray(ep.frames[0])
    frames, latents = generate(first, ep.prompt, steps=2, seed=1, model=model, autoencoder=codec,
                               keep_still=False, return_latents=True)
    h, w = config.profile().sim.image_hw
    T = config.profile().vdm.frames
    assert frames.shape == (T, h, w, 3) and frames.dtype == np.uint8
    assert np.array_equal(frames[0], first)                 # a plan starts at the live frame
    assert latents.shape == (1, T, 3, *codec.cfg.latent_hw)
    again = generate(first, ep.prompt, steps=2, seed=1, model=model, autoencoder=codec, keep_still=False)
    assert np.array_equal(frames, again)                    # one seed, one plan


def test_a_latent_model_checkpoint_is_refused(trained, tmp_path):
    from ttlib.vdm.autoencoder import AutoencoderConfig, KLAutoencoder
    from ttlib.vdm.training import train_video_stage

    ae = KLAutoencoder(AutoencoderConfig.from_profile("ci"))
    latent = train_video_stage("stage1", trained.episodes[:2], ae, mode="VL", run_dir=tmp_path / "vl",
                               steps=1, profile_name="ci", progress=False, cache_dir=None)
    with pytest.raises(ValueError, match="latent video model's checkpoint.*--stages train_avdc_like"):
        load_avdc_like(latent.checkpoint)
    (tmp_path / "root" / "avdc_like").mkdir(parents=True)     # in the baseline's place
    shutil.copy(latent.checkpoint, tmp_path / "root" / "avdc_like" / "checkpoint.pt")
    with pytest.raises(ValueError, match="latent video model's checkpoint"):
        rollout.VideoPlanner("avdc_like", tmp_path / "root").load()


# -- the rollout method ---------------------------------------------------------------------------
@pytest.fixture(scope="module")
def tiny_root(trained, tmp_path_factory):
    """A checkpoints folder with a barely trained diva and avdc_like (and no vdm_autoencoder: the
    baseline does not read one)."""
    from ttlib.data.episodes import sample_episodes_dir
    from ttlib.policy import train_policy
    from ttlib.reproduce import export_checkpoint

    root = tmp_path_factory.mktemp("checkpoints")
    runs = tmp_path_factory.mktemp("runs")
    export_checkpoint(trained.res.checkpoint, root / "avdc_like" / "checkpoint.pt")
    res = train_policy("diva", sample_episodes_dir(), steps=2, run_dir=runs / "diva", profile_name="ci",
                       limit=2, progress=False)
    export_checkpoint(res.checkpoint, root / "diva" / "checkpoint.pt")
    return root


def test_the_avdc_like_method_plans_with_the_regular_prompt_and_acts(tiny_root):
    from ttlib.eval.alignment import intent_from_task, judge
    from ttlib.sim.tasks import regular_prompt, sample_episode_spec

    runner = rollout.make_runner("avdc-like", checkpoints_dir=tiny_root)
    assert runner.planner.name == "avdc_like" and runner.planner.paths[2] is None
    model, codec = runner.planner.load()
    assert isinstance(codec, PixelCodec) and model.mode == "VL"
    world = rollout.make_world()
    try:
        res = rollout.rollout_episode(runner, TEST_SEED, False, max_steps=3, record_video=True,
                                      world=world)
        scene, task = sample_episode_spec(TEST_SEED, False, world.camera)
        want_prompt = regular_prompt(scene, task, world.camera)
        intent = intent_from_task(scene, task, world.camera)
    finally:
        world.close()
    assert res["method"] == "avdc-like" and res["steps"] == 3 and not res["sim_crash"]
    assert res["plan_prompt"] == want_prompt and res["plan_gesture"] is None
    plan = res["plan"]
    h, w = config.profile().sim.image_hw
    assert plan.shape == (config.profile().vdm.frames, h, w, 3) and plan.dtype == np.uint8
    assert np.array_equal(plan[0], res["frames"][0])
    assert res["plan_aligned"] == judge(plan, intent).aligned and res["plan_seconds"] > 0


def test_the_bench_has_an_avdc_like_row(tiny_root, tmp_path, capsys):
    import json

    from ttlib.bench import rollouts as bench

    out = tmp_path / "r.json"
    rc = bench.main(["--methods", "avdc-like", "--episodes", "1", "--seeds",
                     f"{TEST_SEED}:{TEST_SEED + 1}", "--workers", "1", "--max-steps", "2",
                     "--checkpoints", str(tiny_root), "--json", str(out)])
    assert rc == 0
    res = json.loads(out.read_text())
    assert res["rows"]["avdc-like"]["plans_aligned"]["plans"] == 2
    assert res["video_checkpoints"]["avdc-like"] == [str(tiny_root / "avdc_like" / "checkpoint.pt")]
    assert "| AVDC-like + DiVA |" in capsys.readouterr().out


def test_a_missing_avdc_like_checkpoint_names_its_reproduce_stage(tiny_root, tmp_path, capsys):
    from ttlib.bench import rollouts as bench

    root = tmp_path / "checkpoints"
    shutil.copytree(tiny_root, root, ignore=shutil.ignore_patterns("avdc_like"))
    hint = "python -m ttlib reproduce --stages train_avdc_like"
    with pytest.raises(FileNotFoundError, match=hint):
        rollout.run_rollouts("avdc-like", [TEST_SEED], checkpoint=root / "diva" / "checkpoint.pt",
                             checkpoints_dir=root, progress=False)
    with pytest.raises(FileNotFoundError, match=hint):
        rollout.VideoPlanner("avdc_like", tmp_path / "empty")
    assert bench.main(["--methods", "avdc-like", "--checkpoints", str(root)]) == 2
    err = capsys.readouterr().err
    assert str(root / "avdc_like" / "checkpoint.pt") in err and hint in err


# -- the reproduce stage --------------------------------------------------------------------------
def test_the_reproduce_stage_trains_on_runs_data_train_and_ships_avdc_like(tmp_path, monkeypatch):
    from ttlib import reproduce
    from ttlib.data.episodes import sample_episodes_dir

    assert reproduce.DEFAULT_STAGES.index("train_avdc_like") + 1 == reproduce.DEFAULT_STAGES.index(
        "bench_rollouts")
    assert "train_avdc_like" in reproduce.default_stages(config.profile_dict("laptop"))
    monkeypatch.setenv("TT_PROFILE", "ci")            # the ci budget: a few real steps
    monkeypatch.setattr(config, "RUNS", tmp_path)
    (tmp_path / "data").mkdir()
    shutil.copytree(sample_episodes_dir(), tmp_path / "data" / "train")
    shipped = []

    def ship(ckpt, name, metrics, half=True):
        shipped.append((ckpt, name, metrics))
        return f"data_samples/checkpoints/{name}/checkpoint.pt"

    monkeypatch.setattr(reproduce, "_ship", ship)
    out = reproduce.STAGES["train_avdc_like"](None)
    ckpt, name, metrics = shipped[0]
    assert name == "avdc_like" and ckpt == tmp_path / "vdm" / "avdc_like" / "checkpoint.pt"
    assert out["checkpoint"] == "data_samples/checkpoints/avdc_like/checkpoint.pt"
    assert np.isfinite(metrics["final_loss_mean_100"]) and metrics["train_wall_time_s"] > 0
    model, codec = load_avdc_like(ckpt)
    assert model.mode == "VL" and isinstance(codec, PixelCodec)
