"""tools/detail_probe.py: adding back the detail the autoencoder lost on the live frame."""
import pytest
import torch

from _tools import load_tool
from ttlib.data.episodes import load_folder, sample_episodes_dir
from ttlib.vdm.autoencoder import AutoencoderConfig, KLAutoencoder
from ttlib.vdm.still import detail_gate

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
        detail_gate(still, rec0, 0.0)


def test_snap_puts_still_cells_on_the_first_frame_and_leaves_moved_ones():
    from ttlib.vdm.still import snap_still_cells

    torch.manual_seed(0)
    z0 = torch.randn(1, 4, 6, 8)
    z = z0.repeat(3, 1, 1, 1) + 0.1 * torch.randn(3, 4, 6, 8)     # drift everywhere
    z[1, :, :2, :3] += 2.0                                        # a block moved through frame 1
    out = snap_still_cells(z, z0, kappa=0.5)
    moved = torch.zeros(3, 1, 6, 8, dtype=torch.bool)
    moved[1, :, :2, :3] = True
    still = ~moved.expand_as(z)
    assert (out - z0)[still].abs().max() < 0.02                   # drift gone: the first frame's latent
    torch.testing.assert_close(out[moved.expand_as(z)], z[moved.expand_as(z)], atol=1e-4, rtol=0)
    with pytest.raises(ValueError, match="kappa"):
        snap_still_cells(z, z0, kappa=0)

