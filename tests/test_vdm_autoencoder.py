"""The KL autoencoder: shapes, the measured scale, the loss, and clear errors for bad frames."""
import pytest
import torch

from ttlib.vdm.autoencoder import (AutoencoderConfig, KLAutoencoder, autoencoder_loss, decoder_loss,
                                  encoder_fingerprint, finetune_decoder, train_autoencoder)
from ttlib.vdm.frames import frames_to_tensor, to_uint8


pytestmark = pytest.mark.usefixtures("one_torch_thread")

SMALL = AutoencoderConfig(channels=(8, 16), decoder_blocks=1)


def frames(n=6, seed=0):
    return torch.randint(0, 256, (n, 3, 64, 96), generator=torch.Generator().manual_seed(seed),
                         dtype=torch.uint8)


def test_round_trip_shapes_for_images_and_videos():
    torch.manual_seed(0)
    ae = KLAutoencoder(SMALL).eval()
    with torch.no_grad():
        z = ae.encode(frames(4))
        assert z.shape == (4, 4, 16, 24)
        assert ae.decode(z).shape == (4, 3, 64, 96)
        video = frames(6).reshape(2, 3, 3, 64, 96)
        assert ae.encode(video).shape == (2, 3, 4, 16, 24)
        assert ae.decode(ae.encode(video)).shape == video.shape
        assert ae.encode(frames(2).float() / 255).shape == (2, 4, 16, 24)
    assert to_uint8(ae.decode(z.detach())).dtype == torch.uint8


def test_measured_scale_gives_unit_std_latents():
    torch.manual_seed(0)
    ae = KLAutoencoder(SMALL).eval()
    f = frames(8)
    scale = ae.measure_scale(f)
    assert float(ae.scale_factor) == pytest.approx(scale)
    assert "scale_factor" in ae.state_dict()
    with torch.no_grad():
        assert float(ae.encode(f).std()) == pytest.approx(1.0, abs=1e-3)


def test_loss_and_a_few_training_steps(tmp_path):
    model, res = train_autoencoder(frames(8), steps=3, run_dir=tmp_path, cfg=SMALL, batch_size=2,
                                   warmup_steps=0, val_frames=frames(2, seed=1), progress=False)

    assert len(res.losses) == 3 and all(torch.isfinite(torch.tensor(res.losses)))
    assert "val_psnr_db" in res.metrics and "l1" in res.metrics
    from ttlib.train import load_checkpoint
    ckpt = load_checkpoint(res.checkpoint)
    assert float(ckpt["model"]["scale_factor"]) == pytest.approx(float(model.scale_factor))
    loss, logs = autoencoder_loss(model, frames(2))
    assert loss.ndim == 0 and set(logs) == {"l1", "kl"}


def test_decoder_finetune_moves_the_decoder_only_and_lowers_its_error(tmp_path):
    torch.manual_seed(0)
    ae = KLAutoencoder(SMALL)
    ae.scale_factor.fill_(0.7)
    f = frames(4)
    enc_before = {k: v.clone() for k, v in ae.encoder.state_dict().items()}
    dec_before = {k: v.clone() for k, v in ae.decoder.state_dict().items()}
    with torch.no_grad():
        z_before = ae.encode(f)
        mse_before = float(decoder_loss(ae, f)[0])
    ae, res = finetune_decoder(ae, f, steps=30, run_dir=tmp_path, batch_size=4, lr=3e-3,
                               warmup_steps=0, val_frames=f, progress=False)

    # the encoder, its latents and the scale the video model relies on are exactly as before
    assert all(torch.equal(v, ae.encoder.state_dict()[k]) for k, v in enc_before.items())
    assert float(ae.scale_factor) == pytest.approx(0.7)
    with torch.no_grad():
        assert torch.equal(ae.encode(f), z_before)
        mse_after = float(decoder_loss(ae, f)[0])
    assert any(not torch.equal(v, ae.decoder.state_dict()[k]) for k, v in dec_before.items())
    assert mse_after < mse_before
    assert "val_psnr_db" in res.metrics and len(res.losses) == 30
    with pytest.raises(ValueError, match="uint8"):
        finetune_decoder(ae, f.float(), steps=1, progress=False)
    # the run folder belongs to this encoder: another one's fine-tune must not resume from it
    other = KLAutoencoder(SMALL)
    assert encoder_fingerprint(other) != encoder_fingerprint(ae)
    with pytest.raises(ValueError):
        finetune_decoder(other, f, steps=31, run_dir=tmp_path, batch_size=4, progress=False)


def test_decoder_loss_options():
    torch.manual_seed(0)
    ae = KLAutoencoder(SMALL)
    f = frames(2)
    mse, logs = decoder_loss(ae, f)
    l1, _ = decoder_loss(ae, f, loss="l1")
    assert mse.item() == pytest.approx(logs["mse"]) and l1.item() == pytest.approx(logs["l1"])
    torch.manual_seed(1)
    noisy, _ = decoder_loss(ae, f, latent_noise=0.5)
    assert noisy.item() != pytest.approx(mse.item())      # the latents were moved before decoding
    with pytest.raises(ValueError, match="mse"):
        decoder_loss(ae, f, loss="l2")


def test_bad_frames_say_what_was_expected():
    ae = KLAutoencoder(SMALL)
    with pytest.raises(ValueError, match=r"3, 64, 96"):
        ae.encode(torch.zeros(2, 3, 32, 48, dtype=torch.uint8))
    with pytest.raises(ValueError, match="channel-last"):
        ae.encode(torch.zeros(2, 64, 96, 3, dtype=torch.uint8))
    with pytest.raises(ValueError, match="uint8"):
        ae.encode(torch.zeros(2, 3, 64, 96, dtype=torch.int64))
    with pytest.raises(ValueError, match=r"\[0, 1\]"):
        ae.encode(torch.full((2, 3, 64, 96), 255.0))
    with pytest.raises(ValueError, match="latents"):
        ae.decode(torch.zeros(2, 4, 8, 12))
    assert frames_to_tensor(torch.zeros(5, 64, 96, 3, dtype=torch.uint8)).shape == (5, 3, 64, 96)


def test_profile_configs_build():
    from ttlib.config import profile_dict
    for name in ("ci", "laptop", "gpu"):
        assert AutoencoderConfig.from_profile(name).latent_hw == (16, 24)
        assert profile_dict(name)["vdm"]["autoencoder"]["decoder_finetune"]["steps"] > 0


def test_the_decoder_stage_refuses_to_fine_tune_twice():
    # the shipped autoencoder already went through train_vdm_decoder; a second pass would start
    # from the fine-tuned decoder and make a model that `reproduce` cannot make again
    from ttlib.reproduce import stage_train_vdm_decoder
    with pytest.raises(ValueError, match="already has a fine-tuned decoder"):
        stage_train_vdm_decoder(None)
