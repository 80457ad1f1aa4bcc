"""ttlib.policy building blocks: shapes, TokenLearner, goal sampling, DiVA's inputs, normaliser."""
import numpy as np
import pytest
import torch

from ttlib.policy import (ACT, ActionNormalizer, DiVA, PolicyConfig, ResNet18, TokenLearner,
                          describe_shapes, even_goal_indices, temporal_noise_goal_indices)
from ttlib.policy.goals import group_bounds
from ttlib.policy.positions import sinusoidal_1d, sinusoidal_2d

pytestmark = pytest.mark.usefixtures("one_torch_thread")


TINY = dict(image_hw=(32, 48), num_goals=3, chunk=4, dim=32, resnet_width=4, tokens=4,
            token_hidden=16, enc_layers=1, dec_layers=1, heads=2, ffn=64, dropout=0.0)


def tiny(kind="diva", **kw):
    return PolicyConfig(kind=kind, **{**TINY, **kw})


def batch_for(cfg, B=2, seed=0):
    g = torch.Generator().manual_seed(seed)
    H, W = cfg.image_hw
    return {
        "obs_image": torch.randint(0, 256, (B, 3, H, W), generator=g, dtype=torch.uint8),
        "ee_pose": torch.randn(B, 7, generator=g),
        "goal_frames": torch.randint(0, 256, (B, cfg.num_goals, 3, H, W), generator=g, dtype=torch.uint8),
        "actions": torch.randn(B, cfg.chunk, 7, generator=g),
        "action_mask": torch.ones(B, cfg.chunk, dtype=torch.bool),
        "text_tokens": torch.randn(B, 6, 384, generator=g),
        "text_mask": torch.tensor([[True] * 4 + [False] * 2] * B),
        "gesture_image": torch.randint(0, 256, (B, 3, H, W), generator=g, dtype=torch.uint8),
    }


# ---- ResNet ---------------------------------------------------------------------------------
def test_resnet_gives_8x12_at_64x96():
    net = ResNet18(width=4)
    out = net(torch.rand(2, 3, 64, 96))
    assert out.shape == (2, 32, 8, 12)
    assert net.feature_hw((64, 96)) == (8, 12)


def test_resnet_imagenet_layout_gives_8x12_at_256x384():
    net = ResNet18(width=2, stem_stride=2, maxpool=True, strides=(1, 2, 2, 2))
    assert net.total_stride == 32 and net.feature_hw((256, 384)) == (8, 12)
    assert net(torch.rand(1, 3, 256, 384)).shape[-2:] == (8, 12)


def test_resnet_has_2_2_2_2_blocks_and_rejects_bad_norm():
    net = ResNet18(width=4)
    assert [len(stage) for stage in net.layers] == [2, 2, 2, 2]
    with pytest.raises(ValueError, match="norm"):
        ResNet18(width=4, norm="layer")


# ---- TokenLearner ---------------------------------------------------------------------------
def test_tokenlearner_weights_sum_to_one_and_tokens_are_convex_combinations():
    torch.manual_seed(0)
    tl = TokenLearner(dim=8, num_tokens=5, hidden=64)
    x = torch.randn(3, 20, 8)
    tokens, attn = tl(x)
    assert tokens.shape == (3, 5, 8) and attn.shape == (3, 5, 20)
    assert (attn >= 0).all()
    torch.testing.assert_close(attn.sum(-1), torch.ones(3, 5))
    torch.testing.assert_close(tokens, torch.einsum("bsn,bnc->bsc", attn, x))
    # a convex combination stays inside the per-channel range of the inputs
    assert (tokens <= x.max(1, keepdim=True).values + 1e-5).all()
    assert (tokens >= x.min(1, keepdim=True).values - 1e-5).all()


def test_tokenlearner_pools_the_unnormalised_features():
    torch.manual_seed(0)
    tl = TokenLearner(dim=8, num_tokens=4)
    x = torch.randn(2, 10, 8)
    # LayerNorm makes the weights blind to scale; the pooled values are not
    torch.testing.assert_close(tl(3 * x)[0], 3 * tl(x)[0], atol=1e-4, rtol=1e-4)


# ---- goal sampling --------------------------------------------------------------------------
def test_even_goals_span_the_demonstration():
    idx = even_goal_indices(100, 8)
    assert len(idx) == 8 and idx[0] == 0 and idx[-1] == 99
    assert (idx[1:] > idx[:-1]).all()
    assert even_goal_indices(50, 1).tolist() == [49]


@pytest.mark.parametrize("length,n", [(100, 8), (37, 5), (10, 10), (3, 5)])
def test_temporal_noise_one_frame_per_group(length, n):
    g = torch.Generator().manual_seed(1)
    bounds = group_bounds(length, n)
    for _ in range(20):
        idx = temporal_noise_goal_indices(length, n, g)
        assert len(idx) == n and (idx[1:] >= idx[:-1]).all()
        assert idx.min() >= 0 and idx.max() < length
        if length >= n:
            assert ((idx >= bounds[:-1]) & (idx < bounds[1:])).all()


def test_temporal_noise_is_random_but_repeatable():
    a = temporal_noise_goal_indices(100, 8, torch.Generator().manual_seed(3))
    b = temporal_noise_goal_indices(100, 8, torch.Generator().manual_seed(3))
    c = temporal_noise_goal_indices(100, 8, torch.Generator().manual_seed(4))
    assert torch.equal(a, b) and not torch.equal(a, c)


def test_goal_sampling_rejects_empty():
    with pytest.raises(ValueError):
        even_goal_indices(0, 4)
    with pytest.raises(ValueError):
        temporal_noise_goal_indices(10, 0)


# ---- encodings and normaliser ---------------------------------------------------------------
def test_sinusoidal_encodings_shapes_and_distinct_rows():
    e = sinusoidal_1d(10, 16)
    assert e.shape == (10, 16) and torch.cdist(e, e).add(torch.eye(10)).min() > 0.1
    assert sinusoidal_2d(8, 12, 32).shape == (96, 32)


def test_normalizer_round_trip_and_is_saved_with_the_weights():
    acts = torch.randn(500, 7) * torch.tensor([1e-3, 2e-3, 1e-3, 0.0, 0.0, 0.01, 1.0]) + 0.3
    n = ActionNormalizer().fit(acts)
    z = n.normalize(acts)
    torch.testing.assert_close(n.unnormalize(z), acts, atol=1e-5, rtol=1e-5)
    assert z[:, [0, 1, 2, 5, 6]].std(0).sub(1).abs().max() < 0.01
    assert torch.isfinite(z).all()                      # constant dimensions do not blow up
    assert {"mean", "std"} <= set(n.state_dict())


# ---- DiVA -----------------------------------------------------------------------------------
def test_diva_shapes_through_every_stage():
    cfg = tiny()
    model = DiVA(cfg)
    table = dict(describe_shapes(model, batch_for(cfg)))
    S, N, D, k = cfg.tokens, cfg.num_goals, cfg.dim, cfg.chunk
    assert table["input goal_frames"] == (2, N, 3, 32, 48)
    assert table["goal tokens G"] == (2, N * S, D)
    assert table["obs features"] == (2, 4 * 6, D)
    assert table["O = obs tokens + pose token"] == (2, S + 1, D)
    assert table["decoder output"] == (2, k, D)
    assert table["actions (normalised)"] == (2, k, 7)
    assert model._trace is None


def test_diva_accepts_uint8_and_float_and_cached_goal_tokens():
    torch.manual_seed(0)
    cfg = tiny()
    model = DiVA(cfg).eval()
    b = batch_for(cfg)
    with torch.no_grad():
        a = model(b["obs_image"], b["ee_pose"], b["goal_frames"])
        f = model(b["obs_image"].float() / 255, b["ee_pose"], b["goal_frames"].float() / 255)
        c = model(b["obs_image"], b["ee_pose"], goal_tokens=model.encode_goals(b["goal_frames"]))
    torch.testing.assert_close(a, f, atol=1e-5, rtol=1e-4)
    torch.testing.assert_close(a, c)
    assert model.last_attention["goals"].shape == (2, cfg.num_goals, cfg.tokens, 24)


def test_predict_chunk_unnormalises():
    torch.manual_seed(0)
    cfg = tiny()
    model = DiVA(cfg)
    model.fit_normalizers(torch.randn(100, 7) * 5 + 2, torch.randn(100, 7))
    b = batch_for(cfg)
    out = model.predict_chunk(b["obs_image"], b["ee_pose"], b["goal_frames"])
    model.eval()
    with torch.no_grad():
        raw = model(b["obs_image"], b["ee_pose"], b["goal_frames"])
    torch.testing.assert_close(out, model.action_norm.unnormalize(raw))


@pytest.mark.parametrize("change,match", [
    (lambda b: {**b, "goal_frames": b["goal_frames"][:, :2]}, r"goal_frames must have shape \(B, 3, 3, 32, 48\)"),
    (lambda b: {**b, "goal_frames": b["goal_frames"].permute(0, 1, 3, 4, 2)}, "channels-last"),
    (lambda b: {**b, "goal_frames": b["goal_frames"][0]}, "goal_frames must have shape"),
    (lambda b: {**b, "ee_pose": b["ee_pose"][:, :6]}, r"ee_pose must have shape \(B, 7\)"),
    (lambda b: {**b, "obs_image": b["obs_image"][:, :, :16]}, r"obs_image must have shape \(B, 3, 32, 48\)"),
    (lambda b: {**b, "goal_frames": b["goal_frames"][:1]}, "batch"),
    (lambda b: {**b, "goal_frames": None}, "goal_frames"),
])
def test_diva_bad_inputs_say_what_was_expected(change, match):
    cfg = tiny()
    model = DiVA(cfg)
    b = change(batch_for(cfg))
    with pytest.raises(ValueError, match=match):
        model(b["obs_image"], b["ee_pose"], b["goal_frames"])


def test_tiny_diva_overfits_a_fixed_batch():
    torch.manual_seed(0)
    cfg = tiny()
    model = DiVA(cfg)
    b = batch_for(cfg, B=4)
    opt = torch.optim.AdamW(model.parameters(), lr=3e-3)
    losses = []
    for _ in range(60):
        loss, _ = model.loss(b)
        opt.zero_grad()
        loss.backward()
        opt.step()
        losses.append(loss.item())
    assert losses[-1] < 0.25 * losses[0], (losses[0], losses[-1])


def test_config_rejects_unknown_kind_and_fields():
    with pytest.raises(ValueError, match="kind"):
        PolicyConfig(kind="bc")
    with pytest.raises(ValueError, match="unknown PolicyConfig fields"):
        PolicyConfig.from_dict({"widht": 3})


# ---- ACT baselines --------------------------------------------------------------------------
@pytest.mark.parametrize("kind,extra", [("act_v", 0), ("act_vl", 6), ("act_vlg", 6 + 24)])
def test_act_shapes(kind, extra):
    cfg = tiny(kind)
    model = ACT(cfg)
    table = dict(describe_shapes(model, batch_for(cfg)))
    assert table["encoder input"] == (2, 1 + 24 + extra, cfg.dim)
    assert table["actions (normalised)"] == (2, cfg.chunk, 7)


def test_act_ignores_text_padding_and_needs_its_inputs():
    torch.manual_seed(0)
    cfg = tiny("act_vl")
    model = ACT(cfg).eval()
    b = batch_for(cfg)
    junk = b["text_tokens"].clone()
    junk[:, 4:] = 100.0                                # change only the padded positions
    with torch.no_grad():
        a = model(b["obs_image"], b["ee_pose"], b["text_tokens"], b["text_mask"])
        c = model(b["obs_image"], b["ee_pose"], junk, b["text_mask"])
    torch.testing.assert_close(a, c)
    with pytest.raises(ValueError, match="text_tokens"):
        model(b["obs_image"], b["ee_pose"])
    with pytest.raises(ValueError, match="gesture_image"):
        ACT(tiny("act_vlg"))(b["obs_image"], b["ee_pose"], b["text_tokens"], b["text_mask"])


def test_shared_plans_are_encoded_once_with_the_same_result():
    """goal_group: samples that share a plan get the same goal tokens as encoding each one."""
    cfg = tiny()
    model = DiVA(cfg).eval()
    b = batch_for(cfg, B=4)
    b["goal_frames"] = b["goal_frames"][[0, 0, 1, 1]]          # two plans, two samples each
    group = torch.tensor([5, 5, 9, 9])
    with torch.no_grad():
        plain = model(b["obs_image"], b["ee_pose"], b["goal_frames"])
        shared = model(b["obs_image"], b["ee_pose"], b["goal_frames"], goal_group=group)
    assert torch.allclose(plain, shared, atol=1e-5)


def test_act_encodes_an_episode_gesture_once_with_the_same_result():
    """An ACT batch drawn by episode (samples_per_plan): one gesture encoding per episode, the
    same actions as encoding every sample's gesture image."""
    cfg = tiny("act_vlg")
    model = ACT(cfg).eval()
    b = batch_for(cfg, B=4)
    b["gesture_image"] = b["gesture_image"][[0, 0, 1, 1]]
    b["text_tokens"], b["text_mask"] = torch.randn(4, 6, 384), torch.ones(4, 6, dtype=torch.bool)
    args = (b["obs_image"], b["ee_pose"], b["text_tokens"], b["text_mask"], b["gesture_image"])
    seen = []
    model.gesture_encoder.register_forward_hook(lambda m, inp, out: seen.append(inp[0].shape[0]))
    with torch.no_grad():
        plain = model(*args)
        b["goal_group"] = torch.tensor([3, 3, 7, 7])     # as PolicyDataset.sample marks episodes
        shared = model(*model.batch_inputs(b))
    assert seen == [4, 2]                                # two episodes: two gesture encodings
    assert torch.allclose(plain, shared, atol=1e-5)


def test_act_dataset_draws_timesteps_by_episode_with_its_text_and_gesture():
    from ttlib.data.episodes import load_folder, sample_episodes_dir
    from ttlib.policy.dataset import PolicyDataset

    eps = load_folder(sample_episodes_dir(), limit=3)
    ds = PolicyDataset(eps, kind="act_vlg", chunk=10, num_goals=4)
    ds.samples_per_plan, ds.start_samples = 4, (2, 3)
    batch = ds.sample(8, torch.Generator().manual_seed(0))
    assert "goal_frames" not in batch and batch["goal_group"].tolist() == [0, 0, 0, 0, 1, 1, 1, 1]
    ts = [t for _, t in _sampled_timesteps(ds, batch)]
    assert all(t < 3 for t in ts[0:2] + ts[4:6])
    assert torch.equal(batch["gesture_image"][0], batch["gesture_image"][3])
    assert torch.equal(batch["text_tokens"][4], batch["text_tokens"][7])


def test_dataset_groups_samples_by_plan():
    from ttlib.data.episodes import load_folder, sample_episodes_dir
    from ttlib.policy.dataset import PolicyDataset

    eps = load_folder(sample_episodes_dir(), limit=3)
    ds = PolicyDataset(eps, kind="diva", chunk=10, num_goals=4)
    ds.samples_per_plan = 4
    batch = ds.sample(8, torch.Generator().manual_seed(0))
    assert batch["goal_group"].tolist() == [0, 0, 0, 0, 1, 1, 1, 1]
    assert torch.equal(batch["goal_frames"][0], batch["goal_frames"][3])


def test_plan_goals_replace_a_plan_s_frames_with_the_imagined_ones_at_their_rate():
    from ttlib.data.episodes import load_folder, sample_episodes_dir
    from ttlib.policy.dataset import PolicyDataset

    eps = load_folder(sample_episodes_dir(), limit=3)
    ds = PolicyDataset(eps, kind="diva", chunk=10, num_goals=4)
    ds.samples_per_plan = 4
    H, W = eps[0].frames.shape[1:3]
    plan = np.full((8, H, W, 3), 7, np.uint8)            # an imagined plan: every pixel 7
    plan[:, 0, 0, 0] = np.arange(8)                      # each frame tagged with its index
    key = (eps[0].seed, eps[0].deictic_prompt)
    before = ds.sample(8, torch.Generator().manual_seed(0))
    assert ds.set_plan_goals({key: plan, (-1, "no such episode"): plan}, p=0.0) == 1
    assert torch.equal(ds.sample(8, torch.Generator().manual_seed(0))["goal_frames"], before["goal_frames"])
    ds.set_plan_goals({key: plan}, p=1.0)
    seen_plan = seen_demo = 0
    g = torch.Generator().manual_seed(1)
    for _ in range(10):
        b = ds.sample(8, g)
        for i in (0, 4):                                 # the first sample of each plan
            gf = b["goal_frames"][i]
            if bool((gf[:, 1:] == 7).all()):
                seen_plan += 1                           # N of the plan's frames, evenly spaced
                assert gf[:, 0, 0, 0].tolist() == even_goal_indices(8, 4).tolist()
                assert torch.equal(b["goal_frames"][i + 3], gf)   # shared by the plan's samples
            else:
                seen_demo += 1                           # the other episodes keep their demo frames
    assert seen_plan and seen_demo
    with pytest.raises(ValueError, match=r"must be \(T, "):
        ds.set_plan_goals({key: plan[:, :8]}, p=0.5)
    with pytest.raises(ValueError, match=r"in \[0, 1\]"):
        ds.set_plan_goals({key: plan}, p=1.5)
    act = PolicyDataset(eps, kind="act_v", chunk=10)
    with pytest.raises(ValueError, match="act_v policy has none"):
        act.set_plan_goals({key: plan}, p=0.5)


def _sampled_timesteps(ds, batch):
    """The (episode, t) of each sample in a batch, found by its robot state."""
    found = []
    for pose in batch["ee_pose"]:
        hits = [(e, t) for e, p in enumerate(ds.poses) for t in range(len(p)) if torch.equal(p[t], pose)]
        found.append(hits[0])
    return found


def test_start_samples_draw_that_many_timesteps_of_each_plan_from_its_first_steps():
    from ttlib.data.episodes import load_folder, sample_episodes_dir
    from ttlib.policy.dataset import PolicyDataset

    eps = load_folder(sample_episodes_dir(), limit=3)
    ds = PolicyDataset(eps, kind="diva", chunk=10, num_goals=4)
    ds.samples_per_plan, ds.start_samples = 4, (2, 3)
    g = torch.Generator().manual_seed(0)
    early = []
    for _ in range(5):
        ts = [t for _, t in _sampled_timesteps(ds, ds.sample(8, g))]
        assert all(t < 3 for t in ts[0:2] + ts[4:6])     # the first 2 of each plan of 4
        early += ts[2:4] + ts[6:8]
    assert max(early) >= 3                               # the rest are drawn from the whole episode
    ds.start_samples = (4, 3)                            # all of a plan's samples: not allowed
    with pytest.raises(ValueError, match="start_samples"):
        ds.sample(8, g)


def test_pose_normaliser_floor_and_hold_keep_a_closed_loop_tilt_small():
    # The demos never tilt the gripper: two quaternion components are constant. A tilt of 0.01 in
    # closed loop must read as about one std, not thousands (what a floor of 1e-4 gave).
    torch.manual_seed(0)
    poses = torch.randn(500, 7) * 0.05
    poses[:, 5:] = 1e-6 * torch.randn(500, 2)
    model = DiVA(tiny())
    model.fit_normalizers(torch.randn(500, 7), poses)
    tilted = poses[:1].clone()
    tilted[0, 5] += 0.01
    plain = ActionNormalizer(7, min_std=model.pose_norm.min_std).fit(poses)   # floor, no hold
    assert plain.normalize(tilted)[0, 5].abs() <= 1.01
    # The pose normaliser goes further: a component that never varied is held at 0 (its training
    # value), however far a closed-loop tilt moves it; every other component passes unchanged.
    assert model.pose_norm.held.tolist() == [False] * 5 + [True] * 2
    big = tilted.clone()
    big[0, 5:] += 0.1                       # a finger hit the block: ~11 std without the hold
    z = model.pose_norm.normalize(big)
    assert z[0, 5:].abs().max() == 0
    assert z[0, :5].sub(model.pose_norm.normalize(poses[:1])[0, :5]).abs().max() == 0
    # A checkpoint saved before the floor stored std = 1e-4; the floor and the hold hold for it too.
    model.pose_norm.std[5:] = 1e-4
    assert plain.normalize(tilted)[0, 5].abs() <= 1.01 and model.pose_norm.normalize(big)[0, 5] == 0


def test_constant_action_dimensions_are_left_out_of_the_loss_and_held_at_their_mean():
    # Roll and pitch never vary in the demos (std ~5e-5): normalised they are noise. With
    # constant_action_std the loss ignores them and predict_chunk returns their mean.
    from ttlib.policy.base import policy_loss

    torch.manual_seed(0)
    cfg = tiny(constant_action_std=1e-3)
    model = DiVA(cfg)
    actions = torch.randn(400, 7) * 0.01
    actions[:, 3:5] = 3e-5 * torch.randn(400, 2) + torch.tensor([1e-5, -2e-5])
    model.fit_normalizers(actions, torch.randn(400, 7))
    assert model.varying_actions().tolist() == [True, True, True, False, False, True, True]
    batch = batch_for(cfg)
    loss, _ = policy_loss(model, batch)
    # the loss does not change when only the constant dimensions of the target change
    noisy = {**batch, "actions": batch["actions"].clone()}
    noisy["actions"][..., 3:5] += 1.0
    assert torch.equal(policy_loss(model, noisy)[0], loss)
    noisy["actions"][..., 0] += 1.0
    assert not torch.equal(policy_loss(model, noisy)[0], loss)
    chunk = model.predict_chunk(*model.batch_inputs(batch))
    assert torch.equal(chunk[..., 3:5], model.action_norm.mean[3:5].expand_as(chunk[..., 3:5]))
    # the default (0) keeps every dimension, as the checkpoints made before the setting were trained
    assert DiVA(tiny()).varying_actions().all()


def test_action_weights_scale_each_dimension_of_the_loss_and_are_checked():
    from ttlib.policy.base import policy_loss

    torch.manual_seed(0)
    cfg = tiny()
    model = DiVA(cfg).eval()
    model.fit_normalizers(torch.randn(400, 7), torch.randn(400, 7))
    batch = batch_for(cfg)
    torch.manual_seed(1)
    plain, logs = policy_loss(model, batch)
    torch.manual_seed(1)
    ones, _ = policy_loss(model, batch, action_weights=[1.0] * 7)
    assert torch.allclose(plain, ones)
    # weight 0 on the yaw: its error no longer counts; weight 3: it counts three times
    moved = {**batch, "actions": batch["actions"].clone()}
    moved["actions"][..., 5] += 1.0
    w0 = [1, 1, 1, 1, 1, 0, 1]
    torch.manual_seed(1)
    a, _ = policy_loss(model, batch, action_weights=w0)
    torch.manual_seed(1)
    b, logs_b = policy_loss(model, moved, action_weights=w0)
    assert torch.allclose(a, b) and logs_b["l1"] != logs["l1"]      # the logged l1 stays plain
    # l2_weights add a squared error on top: on the yaw only, a unit shift of its target adds the
    # change in (pred - target)**2 and nothing else
    torch.manual_seed(1)
    pred = model.forward_batch(batch)
    target = model.action_norm.normalize(batch["actions"].float())
    w2 = [0, 0, 0, 0, 0, 0.5, 0]
    torch.manual_seed(1)
    c, logs_c = policy_loss(model, batch, l2_weights=w2)
    want = plain + 0.5 * (pred[..., 5] - target[..., 5]).square().mean() / 7
    assert torch.allclose(c, want, atol=1e-5) and logs_c["l1"] == logs["l1"]
    for bad in ([1.0] * 6, [1, 1, 1, 1, 1, -1, 1], [1, 1, 1, 1, 1, float("nan"), 1]):
        with pytest.raises(ValueError, match="action_weights"):
            policy_loss(model, batch, action_weights=bad)
        with pytest.raises(ValueError, match="l2_weights"):
            policy_loss(model, batch, l2_weights=bad)


def test_dataset_frames_are_views_of_the_loaded_episodes():
    """No second copy of every frame while the dataset is built (1,000 episodes: 1.8 GB against 3.1)."""
    import numpy as np

    from ttlib.data.episodes import load_folder, sample_episodes_dir
    from ttlib.policy.dataset import PolicyDataset

    eps = load_folder(sample_episodes_dir(), limit=2)
    ds = PolicyDataset(eps, kind="diva", chunk=10, num_goals=4)
    assert np.shares_memory(ds.frames[0].numpy(), eps[0].frames)
    assert tuple(ds.frames[0].shape[1:]) == (3, *eps[0].frames.shape[1:3])     # channel-first
    assert torch.equal(ds.item(0)["obs_image"], torch.as_tensor(eps[0].frames[0]).permute(2, 0, 1))
