"""The shipped sample episodes: complete, hashed, of today's configuration, and reproducible."""
import numpy as np

from ttlib import config
from ttlib.data import episodes as E
from ttlib.sim import recorder
from ttlib.sim.metrics import episode_success


def test_sample_folder_is_whole_and_current():
    folder = E.sample_episodes_dir()
    manifest = E.read_manifest(folder)
    assert manifest is not None, "record it: see data_samples/episodes/README.md"
    assert manifest["config"] == recorder.default_config(), "the sample is stale: record it again"
    eps = E.load_folder(folder, verify=True)
    ood_lo, ood_hi = config.seed_range("ood_test")
    ind = [e for e in eps if not e.ood]
    ood = [e for e in eps if e.ood]
    assert len(ind) >= 24 and len(ood) >= 8
    assert all(config.split_of_seed(e.seed) == "train" for e in ind)
    assert all(ood_lo <= e.seed < ood_hi for e in ood)
    for e in eps:
        assert e.success["success"]
        ok = episode_success(e.block_poses, e.task["pick"], e.goal, e.task["kind"])
        assert ok["success"], e.seed                      # recomputable from the file alone
        if e.ood:
            assert len({(b["colour"], b["shape"]) for b in e.scene["blocks"]}) == 1
    size = sum(p.stat().st_size for p in folder.iterdir())
    assert size < 10 * 2**20
    assert len(E.load_folder(folder, limit=3, ood=True)) == 3


def test_a_sample_episode_records_again(tmp_path):
    # Byte for byte on the machine that recorded it; on another CPU the physics' float rounding
    # differs by ~1e-11 (measured: an Intel Xeon against the AMD EPYC that recorded
    # the sample), so the frames, the task and the outcome must be equal and the floats close.
    folder = E.sample_episodes_dir()
    seed = E.read_manifest(folder)["episodes"][0]["seed"]
    recorder.record(1, range(seed, seed + 1), tmp_path, workers=1, progress=False)
    name = E.episode_filename(seed)
    ep, shipped = E.load_episode(tmp_path / name), E.load_episode(folder / name)
    assert np.array_equal(ep.frames, shipped.frames)
    assert ep.task == shipped.task and ep.prompt == shipped.prompt and ep.success == shipped.success
    for field in ("actions", "ee_pose", "block_poses"):
        a, b = getattr(ep, field), getattr(shipped, field)
        assert a.shape == b.shape, field
        np.testing.assert_allclose(a, b, rtol=0, atol=1e-6, err_msg=field)
