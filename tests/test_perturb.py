"""Perturbed (DART) demonstrations: the noise is seeded, held for a chunk, never on the gripper or
while the fingers move; the recorded labels are the expert's clean actions; the recorder keeps
perturbed demonstrations in folders of their own."""
import json

import numpy as np
import pytest

from ttlib.data import episodes as E
from ttlib.sim import recorder
from ttlib.sim.demo import run_expert_episode
from ttlib.sim.expert import ScriptedExpert
from ttlib.sim.perturb import ActionNoise, NoiseSettings
from ttlib.sim.scene import Scene
from ttlib.sim.tasks import Task
from ttlib.sim.world import World

HW = (16, 24)
SEED = 300000


@pytest.fixture(scope="module")
def world():
    w = World(image_hw=HW)
    yield w
    w.close()


def test_noise_is_seeded_held_and_spares_the_gripper():
    a = np.array([0.01, 0.0, -0.01, 0.0, 0.0, 0.05, 1.0], np.float32)
    s = NoiseSettings(drift_std=0.002, step_std=0.0, hold=4, p_drift=1.0)
    n1, n2 = ActionNoise(7, s), ActionNoise(7, s)
    out = [n1.perturb(a, "approach") for _ in range(8)]
    assert all(np.array_equal(x, n2.perturb(a, "approach")) for x in out)   # same seed, same noise
    d = [x[:3] - a[:3] for x in out]
    assert np.allclose(d[0], d[3]) and not np.allclose(d[3], d[4])         # held for 4 steps
    assert all(np.array_equal(x[3:], a[3:]) for x in out)                  # rotation and gripper untouched
    quiet = ActionNoise(7, s)
    assert np.array_equal(quiet.perturb(a, "close"), a)                    # fingers closing: no push
    with pytest.raises(ValueError, match="noise settings"):
        ActionNoise(0, NoiseSettings(hold=0))


def test_delayed_turn_holds_the_approach_turn_at_zero_for_its_drawn_steps():
    a = np.array([0.01, 0.0, -0.01, 0.0, 0.0, 0.15, 1.0], np.float32)
    s = NoiseSettings(drift_std=0.0, step_std=0.0, turn_delay_max=20)
    delays = {ActionNoise(seed, s).turn_delay for seed in range(40)}
    assert min(delays) >= 0 and max(delays) <= 20 and len(delays) > 5    # drawn per episode
    n = next(ActionNoise(seed, s) for seed in range(40) if ActionNoise(seed, s).turn_delay >= 3)
    d = n.turn_delay
    out = [n.perturb(a, "approach") for _ in range(d + 2)]
    assert all(x[5] == 0 for x in out[:d]) and out[d][5] == a[5]         # late, then as asked
    assert all(np.array_equal(x[[0, 1, 2, 3, 4, 6]], a[[0, 1, 2, 3, 4, 6]]) for x in out)
    # only the approach's turn waits: a turn in any other phase passes unchanged
    assert ActionNoise(0, NoiseSettings(drift_std=0.0, step_std=0.0, turn_delay_max=20)).perturb(a, "home")[5] == a[5]
    # the translation noise of a seed is the same with and without the delayed turn
    t1, t2 = ActionNoise(5, NoiseSettings()), ActionNoise(5, NoiseSettings(turn_delay_max=20))
    assert all(np.array_equal(t1.perturb(a, "lift")[:3], t2.perturb(a, "lift")[:3]) for _ in range(12))
    # folders recorded before the delayed turn keep their configuration
    assert "turn_delay_max" not in NoiseSettings().to_dict()
    assert NoiseSettings(turn_delay_max=20).to_dict()["turn_delay_max"] == 20
    with pytest.raises(ValueError, match="noise settings"):
        ActionNoise(0, NoiseSettings(turn_delay_max=-1))


def test_labels_are_the_experts_clean_actions_and_the_path_moves_off(world):
    noise = NoiseSettings(drift_std=0.003, step_std=0.001)
    noisy, failure = run_expert_episode(world, SEED, render=False, noise=noise)
    assert failure is None and noisy.success["success"]
    clean, _ = run_expert_episode(world, SEED, render=False)
    # The arm went elsewhere than on the clean run...
    off = np.linalg.norm(noisy.ee_pose[:, None, :3] - clean.ee_pose[None, :, :3], axis=2).min(1)
    assert off.max() > 0.005
    # ...and each recorded action is what the expert says in the state it was recorded in: an
    # expert replayed on the recorded observations gives back exactly the labels.
    expert = ScriptedExpert(Scene.from_dict(noisy.scene), Task.from_dict(noisy.task), world.camera)
    for t in range(len(noisy)):
        obs = {"ee_pose": noisy.ee_pose[t], "block_poses": noisy.block_poses[t],
               "finger_width": noisy.finger_width[t]}
        np.testing.assert_allclose(expert.act(obs), noisy.actions[t], atol=1e-6)


def test_recorder_keeps_perturbed_demonstrations_apart(tmp_path):
    out = tmp_path / "perturbed"
    args = ["--kind", "perturbed", "--episodes", "2", "--seeds", f"{SEED}:{SEED + 10}", "--out",
            str(out), "--image-hw", "16x24"]
    assert recorder.main_record(args) == 0
    manifest = json.loads((out / E.MANIFEST).read_text())
    assert manifest["config"]["kind"] == "perturbed"
    assert manifest["config"]["noise"] == NoiseSettings().to_dict()
    eps = E.load_folder(out, verify=True)
    assert len(eps) == 2 and all(e.prompt for e in eps)        # demonstrations, with prompts
    assert recorder.main_record(args) == 0                      # resumes: both kept
    with pytest.raises(ValueError, match="another configuration"):
        recorder.record(1, range(0, 5), out, image_hw=HW, progress=False)   # clean demos: refused


def test_recorder_perturbed_turn_folder_is_a_kind_of_its_own(tmp_path):
    from ttlib.sim.perturb import TURN_DELAY_MAX

    out = tmp_path / "turn"
    args = ["--kind", "perturbed_turn", "--episodes", "1", "--seeds", f"{SEED}:{SEED + 10}", "--out",
            str(out), "--image-hw", "16x24"]
    assert recorder.main_record(args) == 0
    cfg = json.loads((out / E.MANIFEST).read_text())["config"]
    assert cfg["kind"] == "perturbed_turn" and cfg["noise"]["turn_delay_max"] == TURN_DELAY_MAX
    assert recorder.main_record(["--kind", "perturbed", *args[2:]]) != 0     # refused: another kind
    assert len(E.load_folder(out)) == 1


def test_recorder_second_task_folder_pairs_each_first_frame_with_another_prompt(tmp_path):
    args = ["--episodes", "2", "--seeds", f"{SEED}:{SEED + 10}", "--image-hw", "16x24"]
    assert recorder.main_record(args + ["--out", str(tmp_path / "demo")]) == 0
    assert recorder.main_record(args + ["--kind", "second_task", "--out", str(tmp_path / "second")]) == 0
    manifest = json.loads((tmp_path / "second" / E.MANIFEST).read_text())
    assert manifest["config"]["kind"] == "second_task"
    for a, b in zip(E.load_folder(tmp_path / "demo"), E.load_folder(tmp_path / "second")):
        assert a.seed == b.seed
        np.testing.assert_array_equal(a.frames[0], b.frames[0])     # the same first frame
        assert a.task["pick"] != b.task["pick"] and a.prompt != b.prompt


def test_recorder_twin_task_folder_moves_the_picks_colour_twin(tmp_path):
    """kind twin_task: only seeds whose pick has a colour twin are recorded, each with the first
    frame of the seed's own demonstration and a prompt that names the twin."""
    from ttlib.sim.tasks import sample_episode_spec, twin_task_spec

    seeds = [s for s in range(SEED, SEED + 60) if twin_task_spec(s)[1] is not None][:1]
    assert seeds, "no twin scene among 60 seeds"
    args = ["--episodes", "1", "--seeds", f"{seeds[0]}:{seeds[0] + 1}", "--image-hw", "16x24"]
    assert recorder.main_record(args + ["--out", str(tmp_path / "demo")]) == 0
    assert recorder.main_record(args + ["--kind", "twin_task", "--out", str(tmp_path / "twin")]) == 0
    assert json.loads((tmp_path / "twin" / E.MANIFEST).read_text())["config"]["kind"] == "twin_task"
    (a,), (b,) = E.load_folder(tmp_path / "demo"), E.load_folder(tmp_path / "twin")
    np.testing.assert_array_equal(a.frames[0], b.frames[0])         # the same first frame
    scene, first = sample_episode_spec(seeds[0])
    picked, twin = scene.blocks[a.task["pick"]], scene.blocks[b.task["pick"]]
    assert picked.colour == twin.colour and picked.shape != twin.shape and a.prompt != b.prompt
