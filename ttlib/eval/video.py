"""How close is an imagined video to the real one? PSNR, SSIM and the course's own Frechet distance.

* PSNR per video, from the mean squared error over all its frames (so a video whose first frame is
  copied exactly does not turn into an infinite mean); identical videos give +inf.
* SSIM per frame (Gaussian window 11 x 11, sigma 1.5, the constants of Wang et al. 2004), averaged
  over frames and colour channels; written out with one depthwise convolution.
* TTFD, the course's Frechet distance: the distance between two Gaussians fitted to features of
  real and of imagined videos. FVD does the same with I3D features, whose weights cannot be had
  here, so the features come from a small video network the course trains itself
  (:class:`VideoFeatureNet`, self-supervised on frame order plus the episode's task relation).
  Its numbers compare models within the course; they are not FVD and not comparable to it.

Videos are (B, T, 3, H, W) (or one video (T, 3, H, W)), uint8 or float in [0, 1].
"""
from __future__ import annotations

import math

import numpy as np
import torch
from torch import nn
from torch.nn import functional as F

PSNR_CAP_DB = 100.0       # what an identical video counts as in an average


def _as_videos(x, name: str) -> torch.Tensor:
    """-> float (B, T, 3, H, W) in [0, 1]."""
    if not isinstance(x, torch.Tensor):
        x = torch.as_tensor(np.asarray(x))
    if x.ndim == 4:
        x = x[None]
    if x.ndim != 5 or x.shape[2] != 3:
        hint = " (channel-last? move the 3 to dimension -3)" if x.ndim == 5 and x.shape[-1] == 3 else ""
        raise ValueError(f"{name} must be videos (B, T, 3, H, W) or one video (T, 3, H, W), got "
                         f"{tuple(x.shape)}{hint}")
    if x.dtype == torch.uint8:
        return x.float() / 255.0
    if not torch.is_floating_point(x):
        raise ValueError(f"{name} must be uint8 or float in [0, 1], got {x.dtype}")
    return x.float()


def _pair(pred, target):
    p, t = _as_videos(pred, "pred"), _as_videos(target, "target")
    if p.shape != t.shape:
        raise ValueError(f"pred {tuple(p.shape)} and target {tuple(t.shape)} must have the same shape")
    return p, t


# ---------------------------------------------------------------------------------------------
# PSNR

def psnr_from_mse(mse: float, data_range: float = 1.0) -> float:
    """10 log10(range^2 / mse) in dB; +inf for mse == 0."""
    return math.inf if mse <= 0 else 10.0 * math.log10(data_range**2 / mse)


def psnr(pred, target) -> torch.Tensor:
    """PSNR in dB of each video (B,), from its MSE over all frames and pixels; inf if identical."""
    p, t = _pair(pred, target)
    mse = (p - t).square().flatten(1).mean(1).double()
    return torch.where(mse > 0, 10 * torch.log10(1.0 / mse.clamp_min(1e-30)),
                       torch.full_like(mse, math.inf)).float()


def mean_psnr(values: torch.Tensor, cap_db: float = PSNR_CAP_DB) -> float:
    """The average PSNR, each video capped at ``cap_db`` (identical videos would make it inf)."""
    return float(values.clamp(max=cap_db).mean())


# ---------------------------------------------------------------------------------------------
# SSIM

def gaussian_window(size: int = 11, sigma: float = 1.5) -> torch.Tensor:
    """The size x size Gaussian, normalised to sum 1."""
    x = torch.arange(size, dtype=torch.float64) - (size - 1) / 2
    g = torch.exp(-x**2 / (2 * sigma**2))
    g = g / g.sum()
    return (g[:, None] * g[None, :]).float()


def ssim_frames(x: torch.Tensor, y: torch.Tensor, size: int = 11, sigma: float = 1.5,
                k1: float = 0.01, k2: float = 0.03) -> torch.Tensor:
    """SSIM of each image pair (N,), images (N, C, H, W) in [0, 1]: the mean of :func:`ssim_map`."""
    return ssim_map(x, y, size, sigma, k1, k2).flatten(1).mean(1)


def ssim_map(x: torch.Tensor, y: torch.Tensor, size: int = 11, sigma: float = 1.5,
             k1: float = 0.01, k2: float = 0.03) -> torch.Tensor:
    """SSIM's local map (N, C, H - size + 1, W - size + 1) of images (N, C, H, W) in [0, 1], over
    the valid region (each value the window centred ``size // 2`` pixels in).

    SSIM = (2 mu_x mu_y + C1)(2 s_xy + C2) / ((mu_x^2 + mu_y^2 + C1)(s_x^2 + s_y^2 + C2)): local
    means, variances and covariance under the Gaussian window compare luminance, contrast and
    structure; C1 = (k1 L)^2, C2 = (k2 L)^2 with L = 1 keep flat regions stable.
    """
    n, c, h, w = x.shape
    if h < size or w < size:
        raise ValueError(f"SSIM's {size} x {size} window needs images at least that large, got {h} x {w}")
    win = gaussian_window(size, sigma).to(x)[None, None].expand(c, 1, size, size)

    def blur(z):
        return F.conv2d(z, win, groups=c)

    mu_x, mu_y = blur(x), blur(y)
    var_x = blur(x * x) - mu_x**2
    var_y = blur(y * y) - mu_y**2
    cov = blur(x * y) - mu_x * mu_y
    c1, c2 = k1**2, k2**2
    return ((2 * mu_x * mu_y + c1) * (2 * cov + c2)) / ((mu_x**2 + mu_y**2 + c1) * (var_x + var_y + c2))


def ssim(pred, target) -> torch.Tensor:
    """SSIM of each video (B,): the mean over its frames (and colour channels); 1 if identical."""
    p, t = _pair(pred, target)
    b, tt = p.shape[:2]
    per_frame = ssim_frames(p.flatten(0, 1).double(), t.flatten(0, 1).double())
    return per_frame.reshape(b, tt).mean(1).float()


def moving_windows(target, change: float = 0.04, size: int = 11) -> torch.Tensor:
    """Which of SSIM's windows see a change: (B, T - 1, H - size + 1, W - size + 1) bool over frames
    1..T-1 of ``target`` videos, True where the size x size window holds a pixel whose mean absolute
    difference from frame 0 over the colours exceeds ``change`` (in [0, 1] units)."""
    t = _as_videos(target, "target")
    if t.shape[1] < 2:
        raise ValueError(f"moving windows compare frames 1..T-1 with frame 0: give T >= 2, got {t.shape[1]}")
    changed = ((t[:, 1:] - t[:, :1]).abs().mean(2) > change).float()          # (B, T - 1, H, W)
    b, n = changed.shape[:2]
    windows = F.max_pool2d(changed.flatten(0, 1)[:, None], size, 1)[:, 0] > 0   # any pixel changed
    return windows.reshape(b, n, *windows.shape[-2:])


def ssim_by_region(pred, target, change: float = 0.04, size: int = 11) -> dict:
    """Where a video's SSIM is won or lost: the mean of SSIM's local map over the windows of frames
    1..T-1 that see no pixel the target changed from its frame 0 (``still``) and over those that
    see one (``moving``, :func:`moving_windows`), and the share of moving windows.

        SSIM of frames 1..T-1 = (1 - f) * still + f * moving,   f = moving_fraction

    Copying the first frame scores 1 on every still window, so a plan beats it on SSIM only if
    what it gains where things move outweighs what it loses where nothing does.
    """
    smap, moving = _local_ssim_and_moving(pred, target, change, size)
    pick = lambda m: float(smap[m].mean()) if bool(m.any()) else float("nan")  # noqa: E731
    return {"still": pick(~moving), "moving": pick(moving), "moving_fraction": float(moving.float().mean())}


def _local_ssim_and_moving(pred, target, change: float, size: int) -> tuple[torch.Tensor, torch.Tensor]:
    """SSIM's local map of frames 1..T-1 (mean over colours) and :func:`moving_windows`, both
    (B, T - 1, h', w')."""
    p, t = _pair(pred, target)
    moving = moving_windows(t, change, size)
    smap = ssim_map(p[:, 1:].flatten(0, 1).double(), t[:, 1:].flatten(0, 1).double(), size).mean(1)
    return smap.reshape(moving.shape), moving


def ssim_by_frame(pred, target, change: float = 0.04, size: int = 11) -> list[dict]:
    """:func:`ssim_by_region` frame by frame: for each of frames 1..T-1 the mean SSIM map over all
    its windows (``ssim``), over the still and the moving ones, and the moving share, pooled over
    the videos (measured: a plan loses to copying at frame 1 and wins at the last ones). A frame
    with no moving (or no still) window reports nan there."""
    smap, moving = _local_ssim_and_moving(pred, target, change, size)
    pick = lambda v, m: float(v[m].mean()) if bool(m.any()) else float("nan")  # noqa: E731
    return [{"frame": k + 1, "ssim": float(smap[:, k].mean()), "still": pick(smap[:, k], ~moving[:, k]),
             "moving": pick(smap[:, k], moving[:, k]), "moving_fraction": float(moving[:, k].float().mean())}
            for k in range(moving.shape[1])]


def compare_videos(pred, target) -> dict:
    """Per-video and average PSNR (capped, see :func:`mean_psnr`) and SSIM, as plain numbers."""
    p, s = psnr(pred, target), ssim(pred, target)
    return {"psnr_db": mean_psnr(p), "ssim": float(s.mean()),
            "psnr_db_per_video": p.tolist(), "ssim_per_video": s.tolist()}


# ---------------------------------------------------------------------------------------------
# Frechet distance

def _sqrtm_psd(m: np.ndarray) -> np.ndarray:
    """Square root of a symmetric positive semi-definite matrix by eigendecomposition (negative
    eigenvalues from round-off clipped to 0): always real, no complex parts to discard."""
    vals, vecs = np.linalg.eigh((m + m.T) / 2)
    return (vecs * np.sqrt(np.clip(vals, 0, None))) @ vecs.T


def frechet_distance(feats_a, feats_b) -> float:
    """||mu_a - mu_b||^2 + tr(S_a + S_b - 2 (S_a S_b)^(1/2)) between Gaussians fitted to two sets
    of features (N_a, D) and (N_b, D).

    tr((S_a S_b)^(1/2)) is computed as tr((S_a^(1/2) S_b S_a^(1/2))^(1/2)): the same number (the two
    matrices are similar), but a symmetric PSD one, so its square root is stable even when the
    covariances are singular (fewer samples than dimensions).
    """
    a = np.asarray(feats_a.detach().cpu() if isinstance(feats_a, torch.Tensor) else feats_a, np.float64)
    b = np.asarray(feats_b.detach().cpu() if isinstance(feats_b, torch.Tensor) else feats_b, np.float64)
    if a.ndim != 2 or b.ndim != 2 or a.shape[1] != b.shape[1]:
        raise ValueError(f"features must be (N, D) with the same D, got {a.shape} and {b.shape}")
    if len(a) < 2 or len(b) < 2:
        raise ValueError(f"each set needs at least 2 samples for a covariance, got {len(a)} and {len(b)}")
    mu_a, mu_b = a.mean(0), b.mean(0)
    s_a, s_b = np.cov(a, rowvar=False), np.cov(b, rowvar=False)
    s_a, s_b = np.atleast_2d(s_a), np.atleast_2d(s_b)
    root_a = _sqrtm_psd(s_a)
    cross = _sqrtm_psd(root_a @ s_b @ root_a)
    d = float(((mu_a - mu_b) ** 2).sum() + np.trace(s_a) + np.trace(s_b) - 2 * np.trace(cross))
    return max(d, 0.0)


# ---------------------------------------------------------------------------------------------
# The course's video feature network

ORDER_CLASSES = ("in order", "reversed", "shuffled")


class VideoFeatureNet(nn.Module):
    """(B, T, 3, H, W) -> features (B, dim): a per-frame CNN, then convolutions over the frames.

    Trained to tell whether a clip runs forward, backward or shuffled (which needs it to see
    motion, not just scenes) and, when labels are given, the episode's task relation (which needs
    it to see where blocks end up). Its pooled features are what TTFD compares.
    """

    def __init__(self, width: tuple = (16, 32, 64, 64), dim: int = 128, num_relations: int = 0):
        super().__init__()
        layers, c_prev = [], 3
        for c in width:
            layers += [nn.Conv2d(c_prev, c, 3, stride=2, padding=1), nn.GroupNorm(min(8, c), c), nn.SiLU()]
            c_prev = c
        self.frame_net = nn.Sequential(*layers)
        self.time_net = nn.Sequential(nn.Conv1d(c_prev, dim, 3, padding=1), nn.SiLU(),
                                      nn.Conv1d(dim, dim, 3, padding=1), nn.SiLU())
        self.order_head = nn.Linear(dim, len(ORDER_CLASSES))
        self.relation_head = nn.Linear(dim, num_relations) if num_relations else None
        self.dim = dim

    def forward(self, videos) -> torch.Tensor:
        x = _as_videos(videos, "videos").to(self.order_head.weight.device) * 2 - 1
        b, t = x.shape[:2]
        f = self.frame_net(x.flatten(0, 1)).mean(dim=(2, 3))             # (B*T, C)
        f = self.time_net(f.reshape(b, t, -1).transpose(1, 2))           # (B, dim, T)
        return f.mean(2)

    @torch.no_grad()
    def features(self, videos, batch_size: int = 32) -> torch.Tensor:
        was = self.training
        self.eval()
        out = torch.cat([self(videos[i:i + batch_size]) for i in range(0, len(videos), batch_size)])
        self.train(was)
        return out


def reorder_clips(videos: torch.Tensor, labels: torch.Tensor) -> torch.Tensor:
    """Apply each clip's order label: 0 unchanged, 1 reversed in time, 2 frames shuffled."""
    out = videos.clone()
    t = videos.shape[1]
    for i, lab in enumerate(labels.tolist()):
        if lab == 1:
            out[i] = videos[i].flip(0)
        elif lab == 2:
            perm = torch.randperm(t)
            while t > 2 and (torch.equal(perm, torch.arange(t)) or torch.equal(perm, torch.arange(t).flip(0))):
                perm = torch.randperm(t)
            out[i] = videos[i][perm]
    return out


def feature_net_loss(model, batch):
    """Cross-entropy on the order label (drawn here) + on the relation for in-order clips."""
    videos, relations = batch if isinstance(batch, (tuple, list)) else (batch, None)
    net = getattr(model, "module", model)
    labels = torch.randint(0, len(ORDER_CLASSES), (len(videos),))
    feats = model(reorder_clips(videos, labels))
    loss = F.cross_entropy(net.order_head(feats), labels.to(feats.device))
    logs = {"order_loss": loss.item()}
    if relations is not None and net.relation_head is not None:
        keep = (labels == 0).to(feats.device)
        if keep.any():
            rel = F.cross_entropy(net.relation_head(feats[keep]), relations.to(feats.device)[keep])
            loss = loss + rel
            logs["relation_loss"] = rel.item()
    return loss, logs


def train_feature_net(videos, relations=None, steps: int = 500, run_dir=None, batch_size: int = 16,
                      lr: float = 1e-3, seed: int = 0, progress: bool = True, **net_kwargs):
    """Train :class:`VideoFeatureNet` on clips (N, T, 3, H, W) uint8; ``relations``: (N,) integer
    labels of the task relation or None (order only). Returns (net, TrainResult)."""
    from ttlib.train import TrainConfig, fit

    videos = torch.as_tensor(videos)
    _as_videos(videos[:1], "videos")
    num_rel = 0
    data = (videos,)
    if relations is not None:
        relations = torch.as_tensor(relations, dtype=torch.long)
        if relations.shape != (len(videos),):
            raise ValueError(f"relations must be (N={len(videos)},) integer labels, got {tuple(relations.shape)}")
        num_rel = int(relations.max()) + 1
        data = (videos, relations)
    net = VideoFeatureNet(num_relations=num_rel, **net_kwargs)
    cfg = TrainConfig(steps=steps, batch_size=batch_size, lr=lr, seed=seed, desc="video features",
                      progress=progress)
    config = {"feature_net": {"num_relations": num_rel, **net_kwargs}, "clips": int(len(videos))}
    res = fit(net, feature_net_loss, data, cfg, run_dir=run_dir, config=config)
    return res.model, res


def ttfd(net: VideoFeatureNet, videos_a, videos_b) -> float:
    """TTFD: the course's Frechet distance between two sets of videos, over ``net``'s features."""
    return frechet_distance(net.features(videos_a), net.features(videos_b))
