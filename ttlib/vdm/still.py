"""The static-camera prior: what a plan leaves alone should look exactly like the live frame.

The camera does not move, so every pixel of a plan that shows what the first frame showed should be
that frame's pixel. Two things keep a sampled plan from it (notebook 02b, section 8):

1. drift: latent cells of the table that no one touches wander a little from the first frame's
   latent z_0 (a median of about 0.15 per cell, against more than 1 where the arm or a block goes);
2. the decoder: even a perfect latent decodes to a slightly blurred frame, D(E(x_0)) != x_0.

Both are undone after sampling, from the live frame x_0 alone:

    snap      z_t <- z_t + g_t (z_0 - z_t),  g_t = sigmoid((kappa - c_t) / (kappa / 10)),
              c_t = |z_t - z_0| (the mean over latent channels): about 1 below kappa, 0 above
    detail    x_t = D(z_t) + m_t (x_0 - D(z_0)),  m_t = exp(-(|D(z_t) - D(z_0)| / tau)^2)

The snap's gate is nearly hard: a soft one (exp(-(c/kappa)^2)) pulls the faint change of a grey
block part of the way back and so loses it, where a hard one leaves every cell that changed by more
than kappa as the plan drew it. kappa is chosen on validation scenes so that no plan loses its
alignment (0.6; 0.7 cost 3 of 24 plans). Nothing here looks at the expert's video.
"""
from __future__ import annotations

import torch


def snap_still_cells(latents: torch.Tensor, first_latent: torch.Tensor, kappa: float) -> torch.Tensor:
    """Latents (T, C, h, w) with every cell that lies within about ``kappa`` of the first frame's
    latent (1, C, h, w) put onto it, frame by frame; cells that changed more are left alone."""
    if kappa <= 0:
        raise ValueError(f"kappa must be > 0 (the largest latent change still called 'nothing moved'), "
                         f"got {kappa}")
    change = (latents - first_latent).abs().mean(-3, keepdim=True)           # (T, 1, h, w)
    gate = torch.sigmoid((kappa - change) / (kappa / 10))
    return latents + gate * (first_latent - latents)


def detail_gate(frames: torch.Tensor, rec0: torch.Tensor, tau: float) -> torch.Tensor:
    """m_t = exp(-(|frames - rec0| / tau)^2) per pixel (T, 1, H, W), |.| the mean over colours:
    1 where the plan shows what the decoder's first frame showed, about 0 a few tau away."""
    if tau <= 0:
        raise ValueError(f"tau must be > 0 (or None for no gate), got {tau}")
    return torch.exp(-((frames - rec0).abs().mean(-3, keepdim=True) / tau) ** 2)


def add_first_frame_detail(frames: torch.Tensor, first: torch.Tensor, autoencoder,
                           tau: float | None = 0.1) -> torch.Tensor:
    """Decoded frames (T, 3, H, W) in [-1, 1] + m_t * r, r = x_0 - D(E(x_0)) the detail the
    autoencoder lost on the live frame ``first`` ((1, 3, H, W) uint8); ``tau=None``: no gate."""
    x0 = first.float() / 127.5 - 1
    rec0 = autoencoder.decode(autoencoder.encode(first))                  # (1, 3, H, W)
    gate = torch.ones_like(frames[:, :1]) if tau is None else detail_gate(frames, rec0, tau)
    return (frames + gate * (x0 - rec0)).clamp(-1, 1)


def keep_still(latents: torch.Tensor, first: torch.Tensor, autoencoder, kappa: float,
               tau: float | None = 0.1) -> torch.Tensor:
    """The prior end to end: latents (T, C, h, w) of a plan and the live frame (1, 3, H, W) uint8
    -> frames (T, 3, H, W) in [-1, 1], still cells snapped (kappa) and their detail restored (tau)."""
    z0 = autoencoder.encode(first).to(latents.device)
    frames = autoencoder.decode(snap_still_cells(latents, z0, kappa))
    return add_first_frame_detail(frames, first, autoencoder, tau=tau)
