import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
import torch

from ttlib.train import TrainConfig, fit, load_checkpoint

sys.path.insert(0, str(Path(__file__).parent))
from _tiny import tiny_data, tiny_loss, tiny_model  # noqa: E402


def cfg(**kw):
    base = dict(steps=30, batch_size=16, lr=1e-2, seed=0, bf16=False, progress=False)
    base.update(kw)
    return TrainConfig(**base)


def params(model):
    return torch.cat([p.detach().flatten() for p in model.parameters()])


def test_loss_goes_down_and_is_logged():
    res = fit(tiny_model(), tiny_loss, tiny_data(), cfg(steps=200))
    assert len(res.losses) == 200
    assert sum(res.losses[-20:]) / 20 < 0.5 * sum(res.losses[:20]) / 20
    assert res.plot() is not None


def test_same_seed_same_result_and_other_seed_differs():
    a = fit(tiny_model(), tiny_loss, tiny_data(), cfg())
    b = fit(tiny_model(), tiny_loss, tiny_data(), cfg())
    c = fit(tiny_model(), tiny_loss, tiny_data(), cfg(seed=1))
    assert torch.equal(params(a.model), params(b.model))
    assert not torch.equal(params(a.model), params(c.model))


def test_resume_takes_the_same_steps(tmp_path):
    straight = fit(tiny_model(), tiny_loss, tiny_data(), cfg(steps=30, ema_decay=0.9))
    run = tmp_path / "run"
    fit(tiny_model(), tiny_loss, tiny_data(), cfg(steps=12, ema_decay=0.9), run_dir=run)
    resumed = fit(tiny_model(), tiny_loss, tiny_data(), cfg(steps=30, ema_decay=0.9), run_dir=run)
    assert resumed.resumed_from == 12
    assert torch.allclose(params(straight.model), params(resumed.model), atol=1e-6)
    assert torch.allclose(params(straight.ema_model), params(resumed.ema_model), atol=1e-6)
    assert resumed.losses == pytest.approx(straight.losses, rel=1e-5)


def test_checkpoint_is_plain_data_with_provenance(tmp_path):
    res = fit(tiny_model(), tiny_loss, tiny_data(), cfg(steps=5), run_dir=tmp_path, config={"width": 16})
    ckpt = torch.load(res.checkpoint, weights_only=True)  # never runs code
    assert ckpt["step"] == 5 and len(ckpt["losses"]) == 5
    info = json.loads(res.checkpoint.with_suffix(".json").read_text())
    for key in ("command", "config", "git_commit", "wall_time_s", "metrics", "train_config"):
        assert key in info
    assert info["config"] == {"width": 16}
    # "auto" resolves per machine, so the JSON says what this run used (cfg() sets bf16=False)
    assert info["metrics"]["bf16_autocast"] is False
    assert not list(tmp_path.glob("*.tmp*")), "a temporary file was left behind"
    model = tiny_model()
    load_checkpoint(res.checkpoint, model, expect_config={"width": 16})
    assert torch.equal(params(model), params(res.model))


def test_checkpoint_of_another_config_is_refused(tmp_path):
    fit(tiny_model(), tiny_loss, tiny_data(), cfg(steps=2), run_dir=tmp_path, config={"width": 16})
    with pytest.raises(ValueError, match="width"):
        load_checkpoint(tmp_path / "checkpoint.pt", expect_config={"width": 32})
    with pytest.raises(ValueError, match="another configuration"):
        fit(tiny_model(), tiny_loss, tiny_data(), cfg(steps=4), run_dir=tmp_path, config={"width": 32})


def test_bad_config_is_refused():
    with pytest.raises(ValueError, match="schedule"):
        TrainConfig(steps=1, schedule="linear")
    with pytest.raises(ValueError, match="batch_size"):
        TrainConfig(steps=1, batch_size=0)


def test_nonfinite_loss_stops_with_a_clear_error():
    def bad_loss(model, batch):
        return model(batch[0]).sum() * float("nan")
    with pytest.raises(FloatingPointError, match="learning rate"):
        fit(tiny_model(), bad_loss, tiny_data(), cfg(steps=3))


def test_callable_data_and_bf16_autocast_run():
    def sample(batch_size, generator):
        x = torch.randn(batch_size, 4, generator=generator)
        return x, x[:, :1]
    res = fit(tiny_model(), tiny_loss, sample, cfg(steps=5, bf16=True))
    assert len(res.losses) == 5 and all(torch.isfinite(torch.tensor(res.losses)))


def test_torchrun_two_ranks_match_one_process(tmp_path):
    torchrun = shutil.which("torchrun", path=str(Path(sys.executable).parent)) or "torchrun"
    worker = str(Path(__file__).parent / "_ddp_worker.py")
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    single = tmp_path / "single"
    multi = tmp_path / "multi"
    single.mkdir()
    multi.mkdir()
    subprocess.run([sys.executable, worker, str(single)], check=True, env=env, timeout=240)
    subprocess.run([torchrun, "--standalone", "--nproc_per_node=2", worker, str(multi)], check=True,
                   env=env, timeout=240)
    ref = torch.load(single / "rank0.pt", weights_only=True)
    r0 = torch.load(multi / "rank0.pt", weights_only=True)
    r1 = torch.load(multi / "rank1.pt", weights_only=True)
    for k in ref:
        assert torch.equal(r0[k], r1[k]), f"ranks differ in {k}"
        assert torch.allclose(r0[k], ref[k], atol=1e-5), f"DDP differs from one process in {k}"


def test_uses_bf16_says_what_auto_means_here():
    from ttlib import config
    from ttlib.train import uses_bf16

    assert uses_bf16("cpu", True) and not uses_bf16("cpu", False)
    assert uses_bf16("cpu", "auto") == config.bf16_supported()


def test_a_phase_may_stop_part_way_down_a_longer_cosine():
    from ttlib.train import TrainConfig, _lr_factor

    full = TrainConfig(steps=400, schedule="cosine", warmup_steps=100)
    half = TrainConfig(steps=200, schedule="cosine", warmup_steps=100, schedule_steps=400)
    assert all(_lr_factor(s, half) == _lr_factor(s, full) for s in range(200))
    assert _lr_factor(199, half) > 0.5 > _lr_factor(399, full)
    with pytest.raises(ValueError, match="schedule_steps"):
        TrainConfig(steps=400, schedule_steps=200)
