"""DiVA's grasp-yaw head (PolicyConfig.grasp_yaw_head): the label from a demonstration, the added
loss, and the runner that turns the hand towards the predicted yaw (yaw_control "head")."""
import numpy as np
import pytest
import torch

from ttlib.policy import PolicyConfig, PolicyDataset
from ttlib.policy.action_frame import START_QUAT
from ttlib.policy.base import policy_loss
from ttlib.policy.dataset import grasp_yaw_label
from ttlib.policy.diva import DiVA
from ttlib.sim.transforms import euler_to_quat, quat_multiply, yaw_of

pytestmark = pytest.mark.usefixtures("one_torch_thread")

TINY = dict(image_hw=(32, 48), num_goals=2, chunk=4, dim=16, resnet_width=4, tokens=2, token_hidden=8,
            enc_layers=1, dec_layers=1, heads=2, ffn=32)


def hand_at_yaw(yaw: float) -> np.ndarray:
    """The pointing-down hand turned by `yaw` about its own axis (its world yaw is -yaw)."""
    return np.asarray(quat_multiply(START_QUAT, euler_to_quat((0.0, 0.0, yaw))))


def episode(turn: float, close_at: int | None, L: int = 10) -> dict:
    """A demonstration that turns the hand by `turn` over its first steps and closes at `close_at`."""
    turns = np.minimum(np.arange(L) * 0.15, abs(turn)) * np.sign(turn)
    poses = np.concatenate([np.zeros((L, 3)), np.stack([hand_at_yaw(t) for t in turns])], 1)
    actions = np.zeros((L, 7), np.float32)
    actions[:, 6] = 1.0
    if close_at is not None:
        actions[close_at:, 6] = -1.0
    actions[:, 0] = np.linspace(-0.01, 0.01, L)
    return {"frames": np.random.default_rng(L).integers(0, 255, (L, 32, 48, 3), dtype=np.uint8),
            "actions": actions, "ee_pose": poses.astype(np.float32), "finger_width": np.zeros(L, np.float32)}


def _train_head(model, batch, steps: int = 40) -> float:
    """Train the grasp-yaw head alone on one batch; its last logged error."""
    opt = torch.optim.Adam(model.grasp_yaw.parameters(), lr=3e-2)
    for _ in range(steps):
        loss, logs = policy_loss(model, batch, grasp_yaw_weight=1.0)
        opt.zero_grad()
        loss.backward()
        opt.step()
    return logs["grasp_yaw"]


def test_the_label_is_the_hand_yaw_when_the_fingers_first_close():
    ep = episode(0.3, close_at=6)
    world_yaw = yaw_of(ep["ee_pose"][6, 3:7])
    assert abs(world_yaw + 0.3) < 1e-5                       # the hand's turn is minus the world's yaw
    c, s, valid = grasp_yaw_label(ep["ee_pose"], ep["actions"]).tolist()
    assert valid == 1.0
    np.testing.assert_allclose([c, s], [np.cos(4 * world_yaw), np.sin(4 * world_yaw)], atol=1e-5)
    assert grasp_yaw_label(ep["ee_pose"], episode(0.3, close_at=None)["actions"])[2] == 0.0
    # a cube looks the same every 90 degrees: yaws 90 degrees apart give one label
    far = episode(0.3 + np.pi / 2, close_at=19, L=20)
    np.testing.assert_allclose(grasp_yaw_label(far["ee_pose"], far["actions"])[:2], [c, s], atol=1e-4)


def test_config_checks_and_storage():
    assert "grasp_yaw_head" not in PolicyConfig().to_dict()         # older checkpoints still match
    assert "yaw_control" not in PolicyConfig().to_dict()
    assert PolicyConfig(grasp_yaw_head=True).to_dict()["grasp_yaw_head"] is True
    with pytest.raises(ValueError, match="grasp_yaw_head"):
        PolicyConfig(yaw_control="head")
    with pytest.raises(ValueError, match="yaw_control"):
        PolicyConfig(grasp_yaw_head=True, yaw_control="expert")
    # the ACT baselines may have the head too (DiVA's recipe)
    assert PolicyConfig(kind="act_v", grasp_yaw_head=True, yaw_control="head").grasp_yaw_head


def test_act_head_learns_from_the_same_labels_and_ignores_text_padding():
    from ttlib.policy.act import ACT

    eps = [episode(0.3, 6), episode(-0.2, 5), episode(0.0, None)]
    for ep in eps:
        ep["instruction"] = "pick up the red block and put it on the blue one"
    data = PolicyDataset(eps, kind="act_vl", chunk=4, num_goals=2, prompt_field="instruction")
    data.grasp_yaw_labels, data.samples_per_plan, data.start_samples = True, 3, (1, 2)
    batch = data.sample(6, torch.Generator().manual_seed(0))
    assert "goal_frames" not in batch and batch["grasp_yaw"].shape == (6, 2)
    torch.manual_seed(0)
    model = ACT(PolicyConfig(**{**TINY, "kind": "act_vl"}, grasp_yaw_head=True)).eval()
    model.fit_normalizers(data.all_actions(), data.all_poses())
    _, logs = policy_loss(model, batch, grasp_yaw_weight=1.0)
    first = logs["grasp_yaw"]
    assert model.predicted_grasp_yaw().shape == (6,)
    # padding tokens do not move the head: the same prompt padded further gives the same yaw
    b2 = dict(batch)
    pad = torch.zeros_like(b2["text_tokens"][:, :3]) + 5.0
    b2["text_tokens"] = torch.cat([b2["text_tokens"], pad], 1)
    b2["text_mask"] = torch.cat([b2["text_mask"], torch.zeros(6, 3, dtype=torch.bool)], 1)
    with torch.no_grad():
        model(*model.batch_inputs(batch))
        y1 = model.last_grasp_yaw.clone()
        model(*model.batch_inputs(b2))
    assert torch.allclose(y1, model.last_grasp_yaw, atol=1e-5)
    assert _train_head(model, batch) < 0.5 * first


def test_head_loss_and_labels_in_batches():
    eps = [episode(0.3, 6), episode(-0.2, 5), episode(0.0, None)]
    data = PolicyDataset(eps, chunk=4, num_goals=2)
    assert "grasp_yaw" not in data.sample(4, torch.Generator().manual_seed(0))   # off by default
    data.grasp_yaw_labels, data.samples_per_plan = True, 2
    batch = data.sample(6, torch.Generator().manual_seed(0))
    assert batch["grasp_yaw"].shape == (6, 2) and batch["grasp_yaw_mask"].dtype == torch.bool
    torch.manual_seed(0)
    model = DiVA(PolicyConfig(**TINY, grasp_yaw_head=True)).eval()   # eval: no dropout, same numbers twice
    model.fit_normalizers(data.all_actions(), data.all_poses())
    plain, logs0 = policy_loss(model, batch)
    assert "grasp_yaw" not in logs0
    total, logs = policy_loss(model, batch, grasp_yaw_weight=2.0)
    valid = batch["grasp_yaw_mask"].float()
    err = ((model.last_grasp_yaw.detach() - batch["grasp_yaw"]).square().sum(-1) * valid).sum() / valid.sum()
    assert logs["grasp_yaw"] == pytest.approx(float(err), rel=1e-5)
    assert float(total.detach()) == pytest.approx(float(plain.detach()) + 2.0 * float(err), rel=1e-5)
    yaw = model.predicted_grasp_yaw()
    assert yaw.shape == (6,) and bool((yaw.abs() <= np.pi / 4 + 1e-6).all())
    with pytest.raises(ValueError, match="grasp_yaw_head"):
        policy_loss(DiVA(PolicyConfig(**TINY)), batch, grasp_yaw_weight=1.0)
    # training the head lowers its error on a fixed batch
    assert _train_head(model, batch) < 0.5 * float(err)


def test_runner_turns_towards_the_predicted_yaw():
    from ttlib.eval.rollout import PolicyRunner
    from ttlib.sim.expert import TURN

    model = DiVA(PolicyConfig(**TINY, grasp_yaw_head=True))
    runner = PolicyRunner(model, "x")
    assert runner.yaw_control == "chunk"
    a = np.array([0.01, 0.0, 0.0, 0.0, 0.0, 0.05, 1.0], np.float32)
    pose = np.concatenate([np.zeros(3), hand_at_yaw(0.0)])
    runner.grasp_yaw = -0.3                     # as the first query would have set it (world yaw)
    np.testing.assert_array_equal(runner.step_action(a, pose), a)     # "chunk": the policy's own turn
    runner.yaw_control = "head"
    out = runner.step_action(a, pose)
    assert out[5] == pytest.approx(TURN)        # towards world yaw -0.3 = the hand's turn +0.3, at the rate
    np.testing.assert_array_equal(np.delete(out, 5), np.delete(a, 5))
    near = np.concatenate([np.zeros(3), hand_at_yaw(0.25)])
    assert runner.step_action(a, near)[5] == pytest.approx(0.05, abs=1e-5)   # the rest of the turn
    with pytest.raises(ValueError, match="grasp-yaw head"):
        PolicyRunner(DiVA(PolicyConfig(**TINY)), "x").yaw_control = "head"
    # the first query of an episode sets the yaw the rest of it turns to; later queries keep it
    runner.grasp_yaw = None
    with torch.no_grad():
        runner.extra_inputs = {"goal_tokens": model.encode_goals(torch.zeros(1, 2, 3, 32, 48, dtype=torch.uint8))}
    obs = {"frame": np.zeros((32, 48, 3), np.uint8), "ee_pose": pose.astype(np.float32)}
    assert runner.act(obs).shape == (4, 7)
    first = runner.grasp_yaw
    assert first == pytest.approx(float(model.predicted_grasp_yaw()[0]))
    runner.act({**obs, "frame": np.full((32, 48, 3), 200, np.uint8)})
    assert runner.grasp_yaw == first


def test_the_head_is_the_last_module_so_old_runs_resume_and_seeds_start_alike():
    """The optimizer state of a checkpoint is matched to parameters by position, and the seeded
    start draws the layers in order: the head comes after every other layer, in DiVA and ACT."""
    from ttlib.policy.act import ACT

    for model in (DiVA(PolicyConfig(**TINY, grasp_yaw_head=True)),
                  ACT(PolicyConfig(**{**TINY, "kind": "act_vl"}, grasp_yaw_head=True))):
        names = [n for n, _ in model.named_parameters()]
        assert all(n.startswith("grasp_yaw.") for n in names[-4:]) and names[-5].split(".")[0] != "grasp_yaw"
    torch.manual_seed(0)
    plain = DiVA(PolicyConfig(**TINY))
    torch.manual_seed(0)
    headed = DiVA(PolicyConfig(**TINY, grasp_yaw_head=True))
    for (n, a), (_, b) in zip(plain.named_parameters(), headed.named_parameters()):
        assert torch.equal(a, b), n               # the head draws after everything else


def test_the_quarter_turn_error_is_taken_modulo_a_quarter_turn():
    from ttlib.sim.transforms import quarter_turn_error

    q = np.pi / 2
    assert quarter_turn_error(0.0, q) == pytest.approx(0.0, abs=1e-9)          # the same grasp
    assert quarter_turn_error(np.radians(44), np.radians(-44)) == pytest.approx(2.0)
    assert quarter_turn_error(np.radians(10), np.radians(55)) == pytest.approx(45.0)   # the worst
    assert np.allclose(quarter_turn_error([0.0, 0.1], [q + 0.1, 0.1]), [np.degrees(0.1), 0.0])
