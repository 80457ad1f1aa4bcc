"""The alignment judge (ttlib.eval.alignment) on the shipped sample episodes: ground truth passes,
videos that do something else fail, and bad input says what is wrong."""
import itertools

import numpy as np
import pytest

from ttlib.data.episodes import load_folder, sample_episodes_dir
from ttlib.eval import alignment as A
from ttlib.sim.camera import Camera
from ttlib.sim.scene import BLOCK_SIZE, Scene
from ttlib.sim.tasks import RELATIONS, Task, goal_position, task_problem

# sample indices: 0 near, 1 stack (other colour), 24 OOD near, 27 OOD stack (a twin of its colour)
CASES = [0, 1, 24, 27]


@pytest.fixture(scope="module")
def episodes():
    return load_folder(sample_episodes_dir())


def video(ep, n=8):
    return A.subsample(ep.frames, n)


def box_blur(v):
    """3 x 3 box blur of each frame (edges repeated), back to uint8."""
    f = np.pad(v.astype(float), ((0, 0), (1, 1), (1, 1), (0, 0)), mode="edge")
    h, w = v.shape[1:3]
    out = sum(f[:, dy:dy + h, dx:dx + w] for dy in range(3) for dx in range(3)) / 9
    return out.round().astype(np.uint8)


def add_noise(v, sigma=8.0, seed=0):
    noisy = v + np.random.default_rng(seed).normal(0, sigma, v.shape)
    return noisy.round().clip(0, 255).astype(np.uint8)


def scene_camera(ep):
    return Scene.from_dict(ep.scene), Camera.from_dict(ep.camera)


def feasible_tasks(ep):
    scene, camera = scene_camera(ep)
    for relation, (pick, ref) in itertools.product(RELATIONS, itertools.permutations(range(4), 2)):
        task = Task(relation, pick, ref)
        if task_problem(scene, task, camera) is None:
            yield task


def intent_for(ep, task):
    scene, camera = scene_camera(ep)
    return A.intent_from_task(scene, task, camera)


# -- ground truth -----------------------------------------------------------------------------
def test_ground_truth_videos_are_aligned(episodes):
    for ep in episodes:
        j = A.judge(video(ep), A.intent_of(ep))
        assert j.aligned, (ep.seed, j.reason)
        assert j.reason.startswith("aligned")
        assert j.pick_left < 0.1
        assert j.goal_distance_px < 2.0
        assert j.pick_moved_px > 10.0            # the block really travelled
        assert max(j.others_moved_px.values()) < 1.0
        assert set(j.others_kept) == set(range(4)) - {ep.task["pick"]}


def test_ground_truth_survives_blur_and_noise(episodes):
    """A generated video is blurrier and noisier than a rendered one; the judge must not care."""
    for k, ep in enumerate(episodes):
        j = A.judge(add_noise(box_blur(video(ep)), seed=k), A.intent_of(ep))
        assert j.aligned, (ep.seed, j.reason)


def test_ground_truth_survives_a_colour_drift(episodes):
    """A generated video may drift in colour after its first (real) frame."""
    for ep in episodes:
        v = video(ep).astype(int)
        v[1:] += (12, 0, -12)
        j = A.judge(v.clip(0, 255).astype(np.uint8), A.intent_of(ep))
        assert j.aligned, (ep.seed, j.reason)


def test_intent_from_task_matches_the_recorded_intent(episodes):
    for ep in episodes:
        scene, camera = scene_camera(ep)
        a, b = A.intent_of(ep), A.intent_from_task(scene, Task.from_dict(ep.task), camera)
        assert (a.pick, a.place_ref, a.kind, a.others) == (b.pick, b.place_ref, b.kind, b.others)
        assert np.allclose(a.pick_px, b.pick_px, atol=0.05)
        assert np.allclose(a.goal_px, b.goal_px, atol=0.05)
        assert np.allclose(a.others_px, b.others_px, atol=0.05)
        ref = np.array(a.start_px(a.place_ref))
        if a.kind == "stack":   # the centre of a block on top shows a few pixels above the ref's
            assert abs(a.goal_px[0] - ref[0]) < 2.0 and 2.5 < ref[1] - a.goal_px[1] < 6.0
        else:                   # two block sizes away: ~16 to 20 px at 96 px width
            assert 12.0 < np.hypot(*(np.array(a.goal_px) - ref)) < 22.0


# -- videos that do something else --------------------------------------------------------------
def test_another_episodes_intent_is_rejected(episodes):
    n = len(episodes)
    for i, ep in enumerate(episodes):
        other = episodes[(i + 1) % n]
        j = A.judge(video(ep), A.intent_of(other))
        assert not j.aligned, (ep.seed, other.seed, j.reason)


@pytest.mark.parametrize("k", CASES)
def test_nothing_moved_is_rejected(episodes, k):
    ep = episodes[k]
    still = np.repeat(ep.frames[:1], 8, axis=0)
    j = A.judge(still, A.intent_of(ep))
    assert not j.aligned
    assert "picked block still at its start" in j.reason
    assert j.pick_left > 0.95 and j.pick_end_px is None and j.goal_distance_px == np.inf


@pytest.mark.parametrize("k", CASES)
def test_wrong_block_moved_is_rejected(episodes, k):
    """The recorded video against a task on the same scene that picks another block: for that
    task, the wrong block moved (and the right one stayed)."""
    ep = episodes[k]
    own = ep.task["pick"]
    task = next(t for t in feasible_tasks(ep) if t.pick != own)
    j = A.judge(video(ep), intent_for(ep, task))
    assert not j.aligned
    assert "picked block still at its start" in j.reason
    assert f"block {own} left its start" in j.reason


@pytest.mark.parametrize("k", CASES)
def test_same_block_to_another_goal_is_rejected(episodes, k):
    ep = episodes[k]
    scene, camera = scene_camera(ep)
    own = Task.from_dict(ep.task)
    far = [t for t in feasible_tasks(ep) if t.pick == own.pick and np.linalg.norm(
        goal_position(scene, t, camera) - goal_position(scene, own, camera)) >= 2 * BLOCK_SIZE]
    if not far:
        pytest.skip("no other goal for this block in this scene")
    for task in far:
        j = A.judge(video(ep), intent_for(ep, task))
        assert not j.aligned, (task, j.reason)
        assert "from its goal" in j.reason or "no new blob" in j.reason or "covered" in j.reason


def _paste_block(frames, centre, shift, half=7):
    """Move the square around ``centre`` in the last frame by ``shift`` (dx, dy) pixels, filling
    where it was with table colour; ``shift=None`` only erases it."""
    out = frames.copy()
    last = out[-1]
    x, y = round(centre[0]), round(centre[1])
    patch = last[y - half:y + half + 1, x - half:x + half + 1].copy()
    last[y - half:y + half + 1, x - half:x + half + 1] = A.table_colour(frames[0]).round()
    if shift is not None:
        dx, dy = shift
        last[y + dy - half:y + dy + half + 1, x + dx - half:x + dx + half + 1] = patch
    return out


def test_another_block_disturbed_is_rejected(episodes):
    ep = episodes[0]                   # red cube to the right of the yellow cylinder
    intent = A.intent_of(ep)
    j_other = intent.others.index(2)   # the grey cylinder, far from the goal and the others
    px = intent.others_px[j_other]
    v = video(ep)
    gone = A.judge(_paste_block(v, px, None), intent)
    assert not gone.aligned and "block 2 left its start" in gone.reason
    pushed = A.judge(_paste_block(v, px, (5, 0)), intent)
    assert not pushed.aligned and "block 2" in pushed.reason
    assert pushed.others_moved_px[2] > A.STAY_PX
    nudged = A.judge(_paste_block(v, px, (1, 0)), intent)   # within tolerance: still aligned
    assert nudged.aligned, nudged.reason
    assert 0.5 < nudged.others_moved_px[2] < A.STAY_PX


# -- validation and helpers -------------------------------------------------------------------
def test_validate_judge_on_the_samples(episodes):
    r = A.validate_judge(episodes, frames_per_video=8)
    assert r["videos"] == len(episodes) and r["other_task_videos"] > len(episodes) // 2
    assert r["gt_aligned"] >= 0.98
    assert r["mismatched_aligned"] <= 0.05
    assert r["same_scene_other_task_aligned"] <= 0.05


def test_other_task_differs_from_the_recorded_one(episodes):
    rng = np.random.default_rng(0)
    for ep in episodes[:8]:
        scene, camera = scene_camera(ep)
        own, task = Task.from_dict(ep.task), A.other_task(ep, rng)
        assert task is not None and task_problem(scene, task, camera) is None
        apart = np.linalg.norm(goal_position(scene, task, camera)
                               - goal_position(scene, own, camera))
        assert task.pick != own.pick or apart >= 2 * BLOCK_SIZE


def test_subsample_keeps_first_and_last_uniformly():
    frames = np.arange(85)[:, None, None, None] * np.ones((1, 2, 2, 3), dtype=np.uint8)
    sub = A.subsample(frames, 8)
    idx = sub[:, 0, 0, 0].astype(int)
    assert len(sub) == 8 and idx[0] == 0 and idx[-1] == 84
    assert np.all(np.abs(np.diff(idx) - 12) <= 1)
    assert len(A.subsample(frames[:3], 8)) == 8            # short videos repeat frames
    with pytest.raises(ValueError, match="n >= 2"):
        A.subsample(frames, 1)


def test_bad_input_is_a_clear_value_error(episodes):
    ep = episodes[0]
    intent, v = A.intent_of(ep), video(ep)
    with pytest.raises(ValueError, match="uint8"):
        A.judge(v.astype(np.float32) / 255, intent)
    with pytest.raises(ValueError, match="time axis"):
        A.judge(v[0], intent)
    with pytest.raises(ValueError, match="at least 2 frames"):
        A.judge(v[:1], intent)
    with pytest.raises(ValueError, match="channel-first"):
        A.judge(v.transpose(0, 3, 1, 2), intent)
    with pytest.raises(ValueError, match="made for 64 x 96"):
        A.judge(v[:, ::2, ::2], intent)
    with pytest.raises(ValueError, match="at least 2 episodes"):
        A.validate_judge(episodes[:1])
