"""ttlib.policy training: samples cut from episodes, train_policy through ttlib.train, checkpoints."""
from types import SimpleNamespace

import numpy as np
import pytest
import torch

from ttlib.policy import PolicyConfig, PolicyDataset, load_policy, train_policy, validation_l1
from ttlib.policy.gesture_input import gesture_image

TINY = dict(image_hw=(32, 48), num_goals=3, chunk=4, dim=32, resnet_width=4, tokens=4,
            token_hidden=16, enc_layers=1, dec_layers=1, heads=2, ffn=64, dropout=0.0)


pytestmark = pytest.mark.usefixtures("one_torch_thread")


def fake_episode(length, seed, hw=(32, 48)):
    """An episode with the fields of CONTRACTS.md that the policy reads; frame t is filled with t."""
    rng = np.random.default_rng(seed)
    frames = np.broadcast_to(np.arange(length, dtype=np.uint8)[:, None, None, None],
                             (length, *hw, 3)).copy()
    return SimpleNamespace(frames=frames, actions=rng.normal(size=(length, 7)).astype(np.float32),
                           ee_pose=rng.normal(size=(length, 7)).astype(np.float32),
                           finger_width=rng.uniform(0.0, 0.08, size=length).astype(np.float32),
                           prompt="put the red cube behind the blue cylinder",
                           gesture={"pick_px": (10, 12), "place_px": (30, 20)})


def test_samples_pad_with_the_last_action_and_mask_it():
    ep = fake_episode(9, 0)
    ds = PolicyDataset([ep, fake_episode(12, 1)], chunk=4, num_goals=3)
    assert len(ds) == 9 + 12
    item = ds[7]                                            # t = 7 of a 9-step episode
    assert item["action_mask"].tolist() == [True, True, False, False]
    acts = torch.as_tensor(ep.actions)
    torch.testing.assert_close(item["actions"], acts[[7, 8, 8, 8]])
    torch.testing.assert_close(item["ee_pose"], torch.as_tensor(ep.ee_pose[7]))
    assert item["obs_image"].shape == (3, 32, 48) and int(item["obs_image"][0, 0, 0]) == 7
    assert item["goal_frames"].shape == (3, 3, 32, 48) and item["goal_frames"].dtype == torch.uint8


def test_goal_frames_come_one_per_group_and_batches_repeat():
    ds = PolicyDataset([fake_episode(30, 0)], chunk=4, num_goals=3)
    for s in range(10):
        frame_ids = ds.item(0, torch.Generator().manual_seed(s))["goal_frames"][:, 0, 0, 0]
        assert (frame_ids // 10).tolist() == [0, 1, 2]      # groups [0,10), [10,20), [20,30)
    a = ds.sample(5, torch.Generator().manual_seed(2))
    b = ds.sample(5, torch.Generator().manual_seed(2))
    assert all(torch.equal(a[k], b[k]) for k in a)
    even = PolicyDataset([fake_episode(30, 0)], chunk=4, num_goals=3, temporal_noise=False)
    assert even[0]["goal_frames"][:, 0, 0, 0].tolist() == [0, 14, 29]


def test_dataset_rejects_channels_first_frames():
    ep = fake_episode(5, 0)
    ep.frames = ep.frames.transpose(0, 3, 1, 2)
    with pytest.raises(ValueError, match=r"\(L, H, W, 3\) uint8"):
        PolicyDataset([ep])


def test_gesture_image_marks_pick_red_and_place_green():
    img = gesture_image((64, 96), (20, 30), (70, 10)).int()
    r, g, b = img[:, 30, 20], img[:, 10, 70], img[:, 50, 50]
    assert r[0] > 200 and r[1] < 150 and g[1] > 200 and g[0] < 150
    assert b.tolist() == [255, 255, 255]
    with pytest.raises(ValueError, match="outside"):
        gesture_image((64, 96), (100, 3), (5, 5))


def test_train_policy_saves_a_checkpoint_that_loads_back(tmp_path):
    episodes = [fake_episode(10, s) for s in range(3)]
    res = train_policy("diva", episodes, steps=4, run_dir=tmp_path / "diva", profile_name="ci",
                       batch_size=4, progress=False, **TINY)
    assert len(res.losses) == 4 and all(np.isfinite(res.losses))
    model = load_policy(res.checkpoint)
    torch.testing.assert_close(model.action_norm.mean, res.model.action_norm.mean)
    ds = PolicyDataset(episodes, chunk=4, num_goals=3, temporal_noise=False,
                       gripper_state=model.config.gripper_state)
    b = ds.sample(2, torch.Generator().manual_seed(0))
    args = (b["obs_image"], b["ee_pose"], b["goal_frames"])
    torch.testing.assert_close(model.predict_chunk(*args), res.model.predict_chunk(*args))
    assert np.isfinite(validation_l1(model, ds, batches=1, batch_size=2))
    with pytest.raises(ValueError, match="dim: checkpoint has 32, expected 64"):
        load_policy(res.checkpoint, expect={**model.config.to_dict(), "dim": 64})


def test_gripper_state_appends_the_fingers_opening_to_the_pose(tmp_path):
    from ttlib.eval.rollout import DiVARunner
    from ttlib.policy.inputs import robot_state

    episodes = [fake_episode(10, s) for s in range(3)]
    ds = PolicyDataset(episodes, chunk=4, num_goals=3, gripper_state=True)
    item = ds[3]
    assert item["ee_pose"].shape == (8,)
    torch.testing.assert_close(item["ee_pose"][:7], torch.as_tensor(episodes[0].ee_pose[3]))
    assert float(item["ee_pose"][7]) == pytest.approx(float(episodes[0].finger_width[3]))
    assert PolicyDataset(episodes, chunk=4, num_goals=3)[3]["ee_pose"].shape == (7,)   # the default
    with pytest.raises(ValueError, match="finger_width"):
        robot_state(np.zeros(7), None, True)
    with pytest.raises(ValueError, match="one per pose"):
        robot_state(np.zeros((2, 7)), np.zeros(3), True)
    res = train_policy("diva", episodes, steps=2, run_dir=tmp_path / "g", profile_name="ci",
                       batch_size=4, progress=False, gripper_state=True, **TINY)
    model = load_policy(res.checkpoint)
    assert model.config.gripper_state and model.pose_norm.mean.shape == (8,)
    assert "gripper_state" not in PolicyConfig(**TINY).to_dict()     # older configs still compare equal
    b = ds.sample(2, torch.Generator().manual_seed(0))
    assert model.predict_chunk(b["obs_image"], b["ee_pose"], b["goal_frames"]).shape == (2, 4, 7)
    with pytest.raises(ValueError, match="fingers' opening"):        # a 7-number pose is refused
        model.predict_chunk(b["obs_image"], b["ee_pose"][:, :7], b["goal_frames"])
    # in closed loop the runner appends the observation's finger width the same way
    runner = DiVARunner(model, "diva-oracle")
    obs = {"frame": np.zeros((32, 48, 3), np.uint8), "ee_pose": episodes[0].ee_pose[3],
           "finger_width": float(episodes[0].finger_width[3])}
    _, pose = runner._obs_tensors(obs)
    torch.testing.assert_close(pose[0], item["ee_pose"])


def test_velocity_state_is_the_move_since_the_previous_query_in_training_and_closed_loop(tmp_path):
    from ttlib.eval.rollout import DiVARunner
    from ttlib.policy.inputs import chunk_motion, robot_state

    episodes = [fake_episode(12, s) for s in range(3)]
    ds = PolicyDataset(episodes, chunk=4, num_goals=3, gripper_state=True, velocity_state=True)
    ee = torch.as_tensor(episodes[0].ee_pose, dtype=torch.float32)
    assert ds[0]["ee_pose"].shape == (11,)
    torch.testing.assert_close(ds[0]["ee_pose"][8:], torch.zeros(3))              # nothing moved yet
    torch.testing.assert_close(ds[6]["ee_pose"][8:], ee[6, :3] - ee[2, :3])       # chunk = 4 steps back
    torch.testing.assert_close(ds[2]["ee_pose"][8:], ee[2, :3] - ee[0, :3])       # clamped at the start
    torch.testing.assert_close(chunk_motion(ee, 4)[6], ee[6, :3] - ee[2, :3])
    with pytest.raises(ValueError, match="xyz move"):
        robot_state(np.zeros(7), None, False, np.zeros(2))
    res = train_policy("diva", episodes, steps=2, run_dir=tmp_path / "v", profile_name="ci",
                       batch_size=4, progress=False, gripper_state=True, velocity_state=True, **TINY)
    model = load_policy(res.checkpoint)
    assert model.config.state_dim == 11 and model.pose_norm.mean.shape == (11,)
    assert "velocity_state" not in PolicyConfig(**TINY).to_dict()     # older configs still compare equal
    # closed loop: queried at t = 0, 4, 8 (one chunk apart), the runner sees what training saw
    runner = DiVARunner(model, "diva-oracle")
    runner._motion = None
    for t in (0, 4, 8):
        obs = {"frame": np.zeros((32, 48, 3), np.uint8), "ee_pose": episodes[0].ee_pose[t],
               "finger_width": float(episodes[0].finger_width[t])}
        _, pose = runner._obs_tensors(obs)
        torch.testing.assert_close(pose[0], ds[t]["ee_pose"])
    runner._motion = None                                  # what reset does: a new episode
    _, pose = runner._obs_tensors(obs)
    torch.testing.assert_close(pose[0, 8:], torch.zeros(3))
    # velocity_noise: training samples' move is noised, the rest of the state is not
    noisy = PolicyDataset(episodes, chunk=4, num_goals=3, gripper_state=True, velocity_state=True,
                          velocity_noise=0.05)
    noisy.samples_per_plan = 2
    b = noisy.sample(4, torch.Generator().manual_seed(0))
    item = noisy.item(6, torch.Generator().manual_seed(1))
    torch.testing.assert_close(item["ee_pose"][:8], ds[6]["ee_pose"][:8])
    assert not torch.allclose(item["ee_pose"][8:], ds[6]["ee_pose"][8:])
    assert b["ee_pose"].shape == (4, 11)
    with pytest.raises(ValueError, match="needs velocity_state"):
        PolicyDataset(episodes, chunk=4, num_goals=3, velocity_noise=0.05)
    # a next phase must be given the same model settings: a clear error, not a shape mismatch
    with pytest.raises(ValueError, match="velocity_state: init has True, this run False"):
        train_policy("diva", episodes, steps=1, run_dir=tmp_path / "v2", profile_name="ci",
                     batch_size=4, progress=False, init=res.checkpoint, gripper_state=True, **TINY)


def test_a_second_phase_starts_from_the_first(tmp_path):
    episodes = [fake_episode(10, s) for s in range(3)]
    first = train_policy("diva", episodes, steps=2, run_dir=tmp_path / "p1", profile_name="ci",
                         batch_size=4, progress=False, **TINY)
    other = [fake_episode(10, s + 10) for s in range(3)]    # other actions: other normalisers if refitted
    second = train_policy("diva", other, run_dir=tmp_path / "p2", profile_name="ci", progress=False,
                          init=first.checkpoint, phase={"steps": 3, "batch_size": 4, "schedule": "cosine"},
                          **TINY)
    assert len(second.losses) == 3
    torch.testing.assert_close(second.model.action_norm.mean, first.model.action_norm.mean)
    stored = torch.load(second.checkpoint, weights_only=False)
    assert stored["config"]["init"] == str(first.checkpoint)
    assert stored["train_config"]["schedule"] == "cosine" and stored["train_config"]["batch_size"] == 4
    # the action frame may change between phases (same weights, other labels); other settings may not
    third = train_policy("diva", other, run_dir=tmp_path / "p3", profile_name="ci", progress=False,
                         init=first.checkpoint, phase={"steps": 1, "batch_size": 4}, action_frame="start", **TINY)
    assert load_policy(third.checkpoint).config.action_frame == "start"


def test_dataset_reads_an_episode_folder_and_skips_ood(tmp_path):
    from ttlib.data.episodes import Episode, episode_filename, save_episode, write_manifest

    entries = []
    for seed, ood in ((0, False), (1, False), (3_000_000, True)):
        f = fake_episode(6, seed)
        ep = Episode(frames=f.frames, actions=f.actions, ee_pose=f.ee_pose, gripper=np.ones(6, np.float32),
                     finger_width=np.zeros(6, np.float32), block_poses=np.zeros((6, 4, 7), np.float32),
                     prompt=f.prompt, deictic_prompt="put this there", task={}, scene={},
                     gesture=f.gesture, camera={}, seed=seed, ood=ood, success={})
        name = episode_filename(seed)
        entries.append({"seed": seed, "file": name, "ood": ood, "sha256": save_episode(tmp_path / name, ep)})
    write_manifest(tmp_path, {"episodes": entries})
    ds = PolicyDataset.from_folder(tmp_path, chunk=4, num_goals=3)
    assert len(ds.actions) == 2 and len(ds) == 12


def _write_folder(folder, seeds, length=6):
    from ttlib.data.episodes import Episode, episode_filename, save_episode, write_manifest

    folder.mkdir(parents=True)
    entries = []
    for seed in seeds:
        f = fake_episode(length, seed)
        ep = Episode(frames=f.frames, actions=f.actions, ee_pose=f.ee_pose, gripper=np.ones(length, np.float32),
                     finger_width=np.zeros(length, np.float32),
                     block_poses=np.zeros((length, 4, 7), np.float32), prompt=f.prompt,
                     deictic_prompt="put this there", task={}, scene={}, gesture=f.gesture, camera={},
                     seed=seed, ood=False, success={})
        name = episode_filename(seed)
        entries.append({"seed": seed, "file": name, "ood": False, "sha256": save_episode(folder / name, ep)})
    write_manifest(folder, {"episodes": entries})


def test_a_policy_trains_on_several_folders_at_once(tmp_path):
    """The clean and the perturbed demonstrations are two folders: one dataset reads both."""
    from ttlib.policy.settings import PolicyConfig
    from ttlib.policy.training import dataset_for

    _write_folder(tmp_path / "clean", [0, 1])
    _write_folder(tmp_path / "perturbed", [300000, 300001, 300002], length=5)
    cfg = PolicyConfig(kind="diva", **TINY)
    ds = dataset_for(cfg, [tmp_path / "clean", tmp_path / "perturbed"])
    assert len(ds.actions) == 5 and len(ds) == 2 * 6 + 3 * 5
    with pytest.raises(ValueError, match="no in-distribution episodes"):
        (tmp_path / "empty").mkdir()
        from ttlib.data.episodes import write_manifest
        write_manifest(tmp_path / "empty", {"episodes": []})
        dataset_for(cfg, [tmp_path / "clean", tmp_path / "empty"])


def test_trainings_on_runs_folders_share_one_decompressed_copy_of_the_frames(tmp_path, monkeypatch):
    """load_folder(share_frames=True): the frames are a copy-on-write map of one file per episode,
    equal to the file's own; the policy datasets use it for folders in runs/ only."""
    import shutil

    import numpy as np

    from ttlib import config
    from ttlib.data.episodes import FRAMES_CACHE, load_folder, sample_episodes_dir
    from ttlib.policy.settings import PolicyConfig
    from ttlib.policy.training import dataset_for

    folder = tmp_path / "runs" / "data" / "train"
    shutil.copytree(sample_episodes_dir(), folder)
    plain = load_folder(folder, limit=3, ood=False)
    shared = load_folder(folder, limit=3, ood=False, share_frames=True)
    assert len(list((folder / FRAMES_CACHE).glob("*.npy"))) == 3
    for a, b in zip(plain, shared):
        assert isinstance(b.frames, np.memmap) and np.array_equal(a.frames, b.frames)
    again = load_folder(folder, limit=3, ood=False, share_frames=True)   # read back, not rewritten
    assert np.array_equal(again[0].frames, plain[0].frames)
    monkeypatch.setattr(config, "RUNS", tmp_path / "runs")
    shutil.rmtree(folder / FRAMES_CACHE)
    ds = dataset_for(PolicyConfig.from_profile("diva", "ci"), [folder], limit=2)
    assert len(list((folder / FRAMES_CACHE).glob("*.npy"))) == 2      # the dataset wrote and mapped them
    assert np.array_equal(ds.frames[0].permute(0, 2, 3, 1).numpy(), plain[0].frames)
    before = len(list(sample_episodes_dir().glob(f"{FRAMES_CACHE}/*")))
    dataset_for(PolicyConfig.from_profile("diva", "ci"), [sample_episodes_dir()], limit=2)
    assert len(list(sample_episodes_dir().glob(f"{FRAMES_CACHE}/*"))) == before == 0   # never written
