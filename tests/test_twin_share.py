"""tools/twin_share.py: the share of a leg's draws that go to colour-twin clips."""
import json
import zipfile

from _tools import load_tool
from ttlib import config
from ttlib.sim.tasks import colour_twin, sample_episode_spec

share = load_tool("twin_share")


def _folder(path, seeds):
    """A folder with a manifest and episode files that hold only the metadata the tool reads."""
    path.mkdir(parents=True)
    episodes, twins = [], 0
    for seed in seeds:
        scene, task = sample_episode_spec(seed, ood=False)
        twins += colour_twin(scene, task.pick) is not None
        name = f"episode_{seed:07d}.npz"
        with zipfile.ZipFile(path / name, "w") as zf:
            zf.writestr("meta.json", json.dumps({"scene": scene.to_dict(), "task": task.to_dict()}))
        episodes.append({"file": name, "seed": seed})
    (path / "manifest.json").write_text(json.dumps({"episodes": episodes}))
    return twins


def test_the_share_counts_the_twin_clips_and_weighs_them_by_the_factor(tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(config, "RUNS", tmp_path)
    t1 = _folder(tmp_path / "data" / "a", range(100, 130))
    t2 = _folder(tmp_path / "data" / "b", range(130, 150))
    assert share.twin_counts(tmp_path / "data" / "a") == (30, t1) and 0 < t1 < 30
    assert share.main(["--data", "a,b", "--twin-oversample", "2"]) == 0
    expected = 2 * (t1 + t2) / (2 * (t1 + t2) + 50 - t1 - t2)
    assert capsys.readouterr().out.strip().endswith(f"{expected:.3f} of the draws")


def test_a_factor_that_is_not_positive_is_refused():
    import pytest

    with pytest.raises(SystemExit):
        share.main(["--data", "train", "--twin-oversample", "0"])


def test_a_folder_without_a_manifest_says_so(tmp_path):
    import pytest

    with pytest.raises(SystemExit, match="has no manifest"):
        share.twin_counts(tmp_path / "nowhere")
