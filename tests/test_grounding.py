"""Prompt grounding (ttlib.eval.grounding): the kept matrix of a model that ignores its prompt, of
one that follows it, and bad input."""
import numpy as np
import pytest

from ttlib.data.episodes import load_folder, sample_episodes_dir
from ttlib.eval import alignment as A
from ttlib.eval.grounding import grounding_prompts, grounding_summary, kept_shares
from ttlib.sim.camera import Camera
from ttlib.sim.scene import Scene
from ttlib.sim.tasks import Task


def test_following_model_hits_every_row_and_contrast_is_negative():
    kept = np.full((4, 4), 0.95)
    np.fill_diagonal(kept, 0.1)
    s = grounding_summary(kept)
    assert s["hit_rate"] == 1.0 and s["moved_most"] == [0, 1, 2, 3]
    assert s["contrast"] == pytest.approx(0.1 - 0.95)
    assert s["chance"] == 0.25


def test_the_same_video_for_every_prompt_is_chance_with_no_contrast():
    ep = load_folder(sample_episodes_dir())[0]           # a recorded demo: its pick block moves
    scene, camera = Scene.from_dict(ep.scene), Camera.from_dict(ep.camera)
    video = A.subsample(ep.frames, 8)
    prompts = grounding_prompts(scene, camera)
    assert [t.pick for t, _ in prompts] == [0, 1, 2, 3] and all(isinstance(p, str) for _, p in prompts)
    kept = np.stack([kept_shares(video, scene, t, camera) for t, _ in prompts])
    pick = Task.from_dict(ep.task).pick
    assert kept[:, pick].max() < 0.5                     # the demo's block left its start ...
    assert np.delete(kept, pick, axis=1).min() > 0.8     # ... the others stayed, whatever is named
    s = grounding_summary(kept)
    assert s["moved_most"] == [pick] * 4
    assert s["hit_rate"] == 0.25 and s["contrast"] == pytest.approx(0.0, abs=1e-9)


@pytest.mark.parametrize("bad", [np.zeros((3, 4)), np.zeros(4), np.zeros((1, 1))])
def test_bad_matrix_says_what_is_expected(bad):
    with pytest.raises(ValueError, match="square"):
        grounding_summary(bad)
