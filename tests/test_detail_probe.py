"""tools/detail_probe.py: adding back the detail the autoencoder lost on the live frame."""
import pytest
import torch

from _tools import load_tool
from ttlib.data.episodes import load_folder, sample_episodes_dir
from ttlib.vdm.autoencoder import AutoencoderConfig, KLAutoencoder

pytestmark = pytest.mark.usefixtures("one_torch_thread")


def test_detail_makes_a_still_plan_exact_and_spares_what_moved():
    probe = load_tool("detail_probe")
    torch.manual_seed(0)
    ae = KLAutoencoder(AutoencoderConfig(channels=(8, 16), decoder_blocks=1)).eval().requires_grad_(False)
    frame = load_folder(sample_episodes_dir(), ood=False, limit=1)[0].frames[0]
    x0 = torch.from_numpy(frame).permute(2, 0, 1).float() / 127.5 - 1
    with torch.no_grad():
        rec0 = ae.decode(ae.encode(torch.from_numpy(frame).permute(2, 0, 1)[None]))
        still = rec0.repeat(3, 1, 1, 1)                          # a plan in which nothing moves
        assert (still - x0).abs().max() > 0.05                   # the decoder alone loses detail
        out = probe.add_first_frame_detail(still, frame, ae, tau=0.1)
        torch.testing.assert_close(out, x0.expand_as(out), atol=1e-5, rtol=0)   # every pixel back
        moved = still.clone()
        moved[1, :, :20, :30] = -moved[1, :, :20, :30]            # something changed in frame 1
        far = (moved[1] - rec0[0]).abs().mean(0) > 0.5           # where it changed a lot: gate ~ 0
        out = probe.add_first_frame_detail(moved, frame, ae, tau=0.1)
        assert torch.allclose(out[1][:, far], moved[1][:, far], atol=1e-3)
        torch.testing.assert_close(out[2], x0, atol=1e-5, rtol=0)
        everywhere = probe.add_first_frame_detail(moved, frame, ae, tau=None)   # no gate
        assert not torch.allclose(everywhere[1][:, far], moved[1][:, far], atol=1e-3)
    with pytest.raises(ValueError, match="tau"):
        probe.detail_gate(still, rec0, 0.0)
