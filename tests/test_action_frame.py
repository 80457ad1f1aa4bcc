"""The policy's action frame (ttlib.policy.action_frame): translations in the hand's start frame
do not turn with the hand, and each executed step is turned back into the hand's frame."""
import numpy as np
import pytest
import torch

from ttlib.policy import PolicyConfig, PolicyDataset
from ttlib.policy.action_frame import START_QUAT, hand_to_start, start_to_hand
from ttlib.sim.transforms import euler_to_quat, quat_multiply, quat_to_matrix

pytestmark = pytest.mark.usefixtures("one_torch_thread")


def hand_at_yaw(yaw: float) -> np.ndarray:
    """The pointing-down hand turned by `yaw` about its own axis (as the world's dyaw turns it)."""
    return np.asarray(quat_multiply(START_QUAT, euler_to_quat((0.0, 0.0, yaw))))


def test_the_start_frame_does_not_turn_with_the_hand():
    move = np.array([0.01, 0.004, -0.002, 0.0, 0.0, 0.1, 1.0], np.float32)
    # at the start pose the two frames are one
    np.testing.assert_allclose(hand_to_start(move, START_QUAT), move, atol=1e-7)
    for yaw in (0.3, -0.7, 1.2):
        q = hand_at_yaw(yaw)
        start = hand_to_start(move, q)
        # the same world motion: hand-frame move at q == start-frame move at the start pose
        world = np.asarray(quat_to_matrix(q)) @ move[:3]
        np.testing.assert_allclose(np.asarray(quat_to_matrix(START_QUAT)) @ start[:3], world, atol=1e-6)
        np.testing.assert_allclose(start[3:], move[3:])                  # rotation, gripper unchanged
        np.testing.assert_allclose(start_to_hand(start, q), move, atol=1e-6)   # and back
        assert abs(start[2] - move[2]) < 1e-6                            # a turn about the hand's axis keeps dz
    # many poses at once: as one at a time
    qs = np.stack([hand_at_yaw(y) for y in (0.1, 0.5)])
    batch = hand_to_start(np.stack([move, move]), qs)
    np.testing.assert_allclose(batch[1], hand_to_start(move, qs[1]), atol=1e-7)


def test_config_dataset_and_runner_use_the_frame():
    from ttlib.eval.rollout import PolicyRunner
    from ttlib.policy.diva import DiVA

    with pytest.raises(ValueError, match="action_frame"):
        PolicyConfig(action_frame="world")
    assert "action_frame" not in PolicyConfig().to_dict()              # older checkpoints still match
    assert PolicyConfig(action_frame="start").to_dict()["action_frame"] == "start"
    rng = np.random.default_rng(0)
    L = 12
    poses = np.concatenate([rng.normal(size=(L, 3)), np.stack([hand_at_yaw(y) for y in np.linspace(0, 0.8, L)])], 1)
    ep = {"frames": np.zeros((L, 16, 24, 3), np.uint8), "actions": rng.normal(size=(L, 7)).astype(np.float32),
          "ee_pose": poses.astype(np.float32), "finger_width": np.zeros(L, np.float32)}
    hand = PolicyDataset([ep], chunk=4, num_goals=2)
    start = PolicyDataset([ep], chunk=4, num_goals=2, action_frame="start")
    np.testing.assert_allclose(start.actions[0].numpy(), hand_to_start(ep["actions"], poses[:, 3:7]), atol=1e-6)
    assert not torch.allclose(start.actions[0][-1, :3], hand.actions[0][-1, :3])
    # the runner turns each executed step into the hand's frame (and leaves a hand-frame policy alone)
    tiny = dict(image_hw=(16, 24), num_goals=2, chunk=4, dim=16, resnet_width=4, tokens=2, token_hidden=8,
                enc_layers=1, dec_layers=1, heads=2, ffn=32)
    a, q = ep["actions"][3], poses[5, 3:7]
    np.testing.assert_array_equal(PolicyRunner(DiVA(PolicyConfig(**tiny)), "x").step_action(a, poses[5]), a)
    runner = PolicyRunner(DiVA(PolicyConfig(**tiny, action_frame="start")), "x")
    np.testing.assert_allclose(runner.step_action(a, poses[5]), start_to_hand(a, q), atol=1e-7)
