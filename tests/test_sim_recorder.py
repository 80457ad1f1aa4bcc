"""The episode files and the recorder: same seed same bytes, resume, refusals, failures skipped."""
import json
import zipfile

import numpy as np
import pytest

from ttlib.data import episodes as E
from ttlib.sim import recorder

SEEDS = range(0, 20)


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    """Two episodes recorded in-process: the reference every test compares against."""
    out = tmp_path_factory.mktemp("rec")
    summary = recorder.record(2, SEEDS, out, workers=1, progress=False)
    return out, summary


def test_record_writes_episodes_and_a_manifest(recorded):
    out, summary = recorded
    assert summary["recorded"] == [0, 1] and summary["missing"] == 0
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["config"] == recorder.default_config()
    assert [e["seed"] for e in manifest["episodes"]] == [0, 1]
    for entry in manifest["episodes"]:
        assert E.file_sha256(out / entry["file"]) == entry["sha256"]
    eps = E.load_folder(out, verify=True)
    ep = eps[0]
    assert ep.seed == 0 and len(ep) == ep.actions.shape[0] == ep.block_poses.shape[0]
    assert ep.frames.dtype == np.uint8 and ep.frames.shape[1:] == (64, 96, 3)
    assert ep.actions.dtype == np.float32 and ep.block_poses.shape[1:] == (4, 7)
    assert set(ep.task) >= {"relation", "pick", "place_ref"} and len(ep.scene["blocks"]) == 4
    assert set(ep.gesture) == {"pick_px", "pick_frame", "place_px", "place_frame"}
    assert set(ep.camera) >= {"intrinsics", "view", "projection", "image_hw"}
    assert ep.success["success"] and ep.ood is False
    assert sorted(np.load(out / E.episode_filename(0)).files)[0] == "actions"   # numpy reads it


def test_same_seed_same_bytes_across_worker_processes(recorded, tmp_path):
    out, _ = recorded
    recorder.record(2, SEEDS, tmp_path, workers=2, progress=False)
    for seed in (0, 1):
        name = E.episode_filename(seed)
        assert (tmp_path / name).read_bytes() == (out / name).read_bytes()
    assert (tmp_path / "manifest.json").read_bytes() == (out / "manifest.json").read_bytes()


def test_zip_members_carry_fixed_dates(recorded):
    out, _ = recorded
    with zipfile.ZipFile(out / E.episode_filename(0)) as zf:
        assert {i.date_time for i in zf.infolist()} == {(1980, 1, 1, 0, 0, 0)}


def test_resume_keeps_finished_episodes_and_redoes_the_rest(recorded, tmp_path):
    out, _ = recorded
    for name in (E.episode_filename(0), E.episode_filename(1), "manifest.json"):
        (tmp_path / name).write_bytes((out / name).read_bytes())
    (tmp_path / E.episode_filename(1)).write_bytes(b"PK\x03\x04 half a file")   # corrupt
    (tmp_path / ".episode_0000002.npz.tmp-999").write_bytes(b"stale")            # killed mid-write
    manifest = json.loads((tmp_path / "manifest.json").read_text())
    manifest["episodes"] = manifest["episodes"][:1]          # the manifest missed one
    (tmp_path / "manifest.json").write_text(json.dumps(manifest))
    summary = recorder.record(3, SEEDS, tmp_path, workers=1, progress=False)
    assert summary["kept"] == [0] and summary["recorded"] == [1, 2]
    assert (tmp_path / E.episode_filename(1)).read_bytes() == (out / E.episode_filename(1)).read_bytes()
    assert not list(tmp_path.glob(".*tmp*"))
    again = recorder.record(3, SEEDS, tmp_path, workers=1, progress=False)
    assert again["recorded"] == [] and again["kept"] == [0, 1, 2]


def test_refuses_a_folder_of_another_configuration(recorded, tmp_path):
    out, _ = recorded
    for name in (E.episode_filename(0), "manifest.json"):
        (tmp_path / name).write_bytes((out / name).read_bytes())
    with pytest.raises(ValueError, match="another configuration"):
        recorder.record(1, SEEDS, tmp_path, workers=1, ood=True, progress=False)
    with pytest.raises(ValueError, match="another configuration"):
        recorder.record(1, SEEDS, tmp_path, workers=1, image_hw=(32, 48), progress=False)
    assert recorder.main_record(["--episodes", "1", "--seeds", "0:20", "--out", str(tmp_path),
                                 "--ood"]) == 2
    assert (tmp_path / E.episode_filename(0)).exists()       # refused: nothing was touched
    summary = recorder.record(1, SEEDS, tmp_path, workers=1, image_hw=(32, 48), overwrite=True,
                              progress=False)
    assert summary["recorded"] == [0]
    assert E.load_episode(tmp_path / E.episode_filename(0)).frames.shape[1:3] == (32, 48)


def test_failed_seeds_are_skipped_and_reported(tmp_path, monkeypatch):
    from ttlib.sim import demo

    real = demo.run_expert_episode

    def flaky(world, seed, **kw):
        ep, failure = real(world, seed, **kw)
        return ep, ("the block dropped (test)" if seed == 1 else failure)

    monkeypatch.setattr(demo, "run_expert_episode", flaky)
    summary = recorder.record(2, range(0, 5), tmp_path, workers=1, progress=False)
    assert summary["recorded"] == [0, 2] and summary["failed"] == [(1, "the block dropped (test)")]
    assert not (tmp_path / E.episode_filename(1)).exists()
    manifest = json.loads((tmp_path / "manifest.json").read_text())
    assert manifest["failed"] == [{"seed": 1, "reason": "the block dropped (test)"}]
    short = recorder.record(3, range(0, 3), tmp_path, workers=1, progress=False)
    assert short["missing"] == 1                             # seed 1 is not retried


def test_cli_arguments(tmp_path, capsys):
    with pytest.raises(SystemExit):
        recorder.main_record(["--episodes", "1", "--out", str(tmp_path)])      # no --seeds
    assert recorder.main_record(["--episodes", "1", "--seeds", "5:2", "--out", str(tmp_path)]) == 2
    assert "B must be greater" in capsys.readouterr().err


def test_load_errors_say_what_is_wrong(tmp_path):
    with pytest.raises(FileNotFoundError, match="record"):
        E.load_episode(tmp_path / "nope.npz")
    (tmp_path / "bad.npz").write_bytes(b"not a zip")
    with pytest.raises(ValueError, match="not a readable episode"):
        E.load_episode(tmp_path / "bad.npz")
    with pytest.raises(FileNotFoundError, match="manifest"):
        E.load_folder(tmp_path)
