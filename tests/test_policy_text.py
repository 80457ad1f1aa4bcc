"""The frozen MiniLM text encoder (ttlib.text) and the ACT baselines that read it."""
import pytest
import torch

from ttlib.policy import ACT, PolicyDataset, policy_loss
from ttlib.policy.settings import PolicyConfig
from ttlib.text import TEXT_DIM, encode_tokens

from test_policy_training import TINY, fake_episode


pytestmark = pytest.mark.usefixtures("one_torch_thread")


def test_encode_tokens_pads_to_a_fixed_length_with_a_mask():
    states, mask = encode_tokens(["stack the magenta cylinder on top of the black cube", "put this there"])
    assert states.shape == (2, 24, TEXT_DIM) and mask.shape == (2, 24) and mask.dtype == torch.bool
    assert mask[0].sum() > mask[1].sum() > 2                 # [CLS] put this there [SEP]
    assert mask[:, 0].all() and not mask[1, -1]
    again, _ = encode_tokens("put this there")               # cached, and the same
    torch.testing.assert_close(again[0], states[1])
    with pytest.raises(ValueError):
        encode_tokens([])


def test_different_prompts_give_different_tokens():
    a, _ = encode_tokens("put the red cube left of the blue cube")
    b, _ = encode_tokens("put the red cube right of the blue cube")
    assert (a - b).abs().max() > 0.1


@pytest.mark.parametrize("kind", ["act_vl", "act_vlg"])
def test_act_with_language_trains_on_episode_samples(kind):
    torch.manual_seed(0)
    cfg = PolicyConfig(kind=kind, **TINY)
    ds = PolicyDataset([fake_episode(8, 0), fake_episode(8, 1)], kind=kind, chunk=cfg.chunk)
    b = ds.sample(2, torch.Generator().manual_seed(0))
    assert b["text_tokens"].shape == (2, cfg.text_len, TEXT_DIM)
    assert ("gesture_image" in b) == (kind == "act_vlg") and "goal_frames" not in b
    model = ACT(cfg)
    loss, logs = policy_loss(model, b)
    loss.backward()
    assert torch.isfinite(loss) and "l1" in logs
