"""The gripper detector the course trains: a small CNN whose heatmap says where the gripper is.

The paper trained YOLOv8 on 450 hand-labelled images. Here the simulator labels the images: the
target point is the end effector's link 11 (``panda_grasptarget``, between the fingertips) projected
into the frame with the episode's camera. That point, not the centre of the dark hand, is what a
gesture needs: at the close frame it sits on the grasped block (measured on the 32 sample episodes:
within 0.35 px of the recorded pick point, 0.3 px above it because the fingers close 4 mm above the
block's centre), while the dark hand's own centre lies about 3 px higher in the image (median
over the same episodes; notebook 04, section 2).

Network (CenterNet-style, output stride 2): a few 3 x 3 convolutions down to 1/4 resolution, one
upsampling back to 1/2 with a skip connection, then two 1 x 1 heads on the 32 x 48 grid (at 64 x 96):

* ``heatmap`` logits: sigmoid(logit) is the probability that the gripper's point falls in that cell;
  the mass around the peak is the detection's **confidence** (:func:`decode`);
* ``offset`` (2 channels): where inside the cell the point lies (sub-cell regression), so the
  position is not quantised to the grid.

A cell ``(i, j)`` covers pixels ``2j, 2j + 1`` (columns) and ``2i, 2i + 1`` (rows); with pixel
centres at integers its centre is at ``x = 2j + 0.5``; a point ``x`` sits at grid coordinate
``u = (x - 0.5) / 2``.

Training (:func:`train_detector`): CenterNet's penalty-reduced focal loss on a Gaussian target
(sigma one cell) plus an L1 loss on the offsets in the 3 x 3 cells around the point; frames where the
point is outside the image train an all-negative heatmap (the "gripper not in view" case).
Augmentation: horizontal flips, integer shifts, brightness and contrast jitter. fp32 on one thread.
"""
from __future__ import annotations

import json
import math
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import torch
from torch import nn
from torch.nn import functional as F

from ttlib import config

DETECTOR_NAME = "labeling_detector"
STRIDE = 2


def shipped_detector_path() -> Path:
    """data_samples/checkpoints/labeling_detector/checkpoint.pt (the course's trained detector)."""
    return config.DATA_SAMPLES / "checkpoints" / DETECTOR_NAME / "checkpoint.pt"


# -------------------------------------------------------------------------------------------------
# Labels: the gripper's point in a frame, from the simulator

def gripper_points(episode) -> np.ndarray:
    """(L, 2): the end effector (link 11, between the fingertips) projected into every frame."""
    from ttlib.sim.camera import Camera

    cam = Camera.from_dict(episode.camera)
    return np.asarray(cam.project(np.asarray(episode.ee_pose)[:, :3]), dtype=np.float32).reshape(-1, 2)


def in_view(points, image_hw, margin: float = 0.0) -> np.ndarray:
    """Boolean per point: inside the image (pixel centres 0..W-1, 0..H-1), ``margin`` px inside."""
    p = np.asarray(points, dtype=float).reshape(-1, 2)
    h, w = image_hw
    return ((p[:, 0] >= -0.5 + margin) & (p[:, 0] <= w - 0.5 - margin)
            & (p[:, 1] >= -0.5 + margin) & (p[:, 1] <= h - 0.5 - margin))


@dataclass
class LabelledFrames:
    """Frames with the gripper's projected point: frames (N, H, W, 3) u8, points (N, 2) px,
    visible (N,) bool (the point lies inside the image), and the seeds of the episodes used."""
    frames: np.ndarray
    points: np.ndarray
    visible: np.ndarray
    seeds: list

    def __len__(self) -> int:
        return len(self.frames)


ARM_HALF_WIDTH, ARM_BELOW = 16, 6   # px at 64 x 96: the arm hangs from the top edge down to the point


def empty_scene(episode) -> np.ndarray:
    """The episode's scene with the arm gone: each pixel's median over the frames in which the arm
    cannot cover it (the gripper's point more than ``ARM_HALF_WIDTH`` px to the side, or the pixel
    more than ``ARM_BELOW`` px below the point; the arm reaches down from the top edge), a frame
    where no gripper is to be found. A plain per-pixel median keeps a ghost of the arm wherever it
    lingered for half of a short episode."""
    frames = np.asarray(episode.frames, dtype=np.float32)
    pts = gripper_points(episode)
    h, w = frames.shape[1:3]
    xs, ys = np.arange(w)[None, None, :], np.arange(h)[None, :, None]
    covered = ((np.abs(xs - pts[:, 0, None, None]) <= ARM_HALF_WIDTH)
               & (ys <= pts[:, 1, None, None] + ARM_BELOW))
    masked = np.where(covered[..., None], np.nan, frames)
    with np.errstate(all="ignore"):
        import warnings

        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)   # a pixel the arm covers in every frame
            out = np.nanmedian(masked, axis=0)
    fallback = np.median(frames, axis=0)
    out = np.where(np.isnan(out), fallback, out)
    return np.round(out).astype(np.uint8)


def training_frames(episodes, n_frames: int = 450, seed: int = 0, key_neighbours: int = 2,
                    random_per_episode: int = 2, negatives: bool = True) -> LabelledFrames:
    """About ``n_frames`` frames showing the gripper, with its projected point, from recorded episodes
    taken in order until enough.

    Per episode: the close and the release frame and the ``key_neighbours`` frames after each (the
    moments the detector is asked about: 6 frames), and ``random_per_episode`` other frames of the
    episode (so the detector also sees the arm in flight and at home): 8 a demonstration, so 450
    frames come from 57 episodes. ``negatives``: one more frame per episode, its
    :func:`empty_scene`, marked not visible, so that "no gripper here" is learnt too.
    """
    from ttlib.labeling.keyframes import key_frames

    rng = np.random.default_rng(seed)
    frames, points, vis, seeds, empty = [], [], [], [], []
    for ep in episodes:
        if len(frames) >= n_frames:
            break
        pts = gripper_points(ep)
        kf = key_frames(ep.gripper)
        chosen = set()
        for t in (kf.close, kf.open):
            chosen.update(range(t, min(len(ep), t + key_neighbours + 1)))
        rest = [t for t in range(len(ep)) if t not in chosen]
        chosen.update(int(t) for t in rng.choice(rest, size=min(random_per_episode, len(rest)), replace=False))
        for t in sorted(chosen)[: n_frames - len(frames)]:
            frames.append(ep.frames[t])
            points.append(pts[t])
            vis.append(bool(in_view(pts[t], ep.image_hw)[0]))
        seeds.append(int(ep.seed))
        if negatives:
            empty.append(empty_scene(ep))
    if not frames:
        raise ValueError("no training frames: pass a non-empty list of recorded episodes")
    frames += empty
    points += [np.full(2, -1000.0, np.float32)] * len(empty)
    vis += [False] * len(empty)
    return LabelledFrames(np.stack(frames), np.stack(points).astype(np.float32), np.asarray(vis), seeds)


# -------------------------------------------------------------------------------------------------
# The network

@dataclass
class DetectorConfig:
    image_hw: tuple = (64, 96)
    width: int = 16          # channels at 1/2 resolution (width / 2 at full, 2 x width at 1/4)
    sigma: float = 1.0       # the heatmap target's Gaussian, in grid cells

    def to_dict(self) -> dict:
        d = asdict(self)
        d["image_hw"] = [int(v) for v in self.image_hw]
        return d

    @staticmethod
    def from_dict(d: dict) -> "DetectorConfig":
        return DetectorConfig(image_hw=tuple(d["image_hw"]), width=int(d["width"]), sigma=float(d["sigma"]))


def _conv(cin, cout, stride=1, dilation=1):
    return nn.Sequential(nn.Conv2d(cin, cout, 3, stride, padding=dilation, dilation=dilation, bias=False),
                         nn.BatchNorm2d(cout), nn.ReLU(inplace=True))


class GripperNet(nn.Module):
    """Frames (B, 3, H, W) in [0, 1] -> heatmap logits (B, 1, H/2, W/2) and offsets (B, 2, H/2, W/2)."""

    def __init__(self, cfg: DetectorConfig | None = None):
        super().__init__()
        self.cfg = cfg or DetectorConfig()
        w = self.cfg.width
        self.stem = nn.Sequential(_conv(3, w // 2), _conv(w // 2, w, stride=2), _conv(w, w))
        self.down = nn.Sequential(_conv(w, 2 * w, stride=2), _conv(2 * w, 2 * w),
                                  _conv(2 * w, 2 * w, dilation=2))
        self.lateral = nn.Conv2d(2 * w, w, 1)
        self.fuse = _conv(w, w)
        self.heatmap = nn.Conv2d(w, 1, 1)
        self.offset = nn.Conv2d(w, 2, 1)
        nn.init.constant_(self.heatmap.bias, -4.0)   # start near "nothing here" (CenterNet's prior)
        self.register_buffer("mean", torch.tensor([0.5, 0.5, 0.5]).view(1, 3, 1, 1))
        self.register_buffer("std", torch.tensor([0.25, 0.25, 0.25]).view(1, 3, 1, 1))

    def forward(self, x):
        x = (x - self.mean) / self.std
        s = self.stem(x)
        d = self.down(s)
        up = F.interpolate(self.lateral(d), size=s.shape[-2:], mode="bilinear", align_corners=False)
        f = self.fuse(s + up)
        return self.heatmap(f), self.offset(f)


def frames_to_tensor(frames) -> torch.Tensor:
    """uint8 frames (N, H, W, 3) or one (H, W, 3) -> float (N, 3, H, W) in [0, 1]."""
    a = np.asarray(frames)
    if a.ndim == 3:
        a = a[None]
    if a.ndim != 4 or a.shape[-1] != 3:
        raise ValueError(f"frames must be (N, H, W, 3) or (H, W, 3) RGB, got shape {a.shape}")
    return torch.from_numpy(np.ascontiguousarray(a)).permute(0, 3, 1, 2).float() / 255.0


# -------------------------------------------------------------------------------------------------
# Targets, loss, decoding

def grid_coords(points) -> np.ndarray:
    """Pixel points (..., 2) -> grid coordinates u = (x - 0.5) / STRIDE."""
    return (np.asarray(points, dtype=np.float32) - 0.5) / STRIDE


def make_targets(points, visible, grid_hw, sigma: float):
    """Gaussian heatmaps (N, 1, h, w), offset targets (N, 2, h, w) and their mask (N, 1, h, w)."""
    n = len(points)
    h, w = grid_hw
    u = torch.as_tensor(grid_coords(points))
    ys = torch.arange(h, dtype=torch.float32).view(1, h, 1)
    xs = torch.arange(w, dtype=torch.float32).view(1, 1, w)
    ux, uy = u[:, 0].view(n, 1, 1), u[:, 1].view(n, 1, 1)
    heat = torch.exp(-((xs - ux) ** 2 + (ys - uy) ** 2) / (2 * sigma ** 2))
    vis = torch.as_tensor(np.asarray(visible, dtype=bool)).view(n, 1, 1)
    heat = torch.where(vis, heat, torch.zeros_like(heat))
    cx, cy = torch.round(ux), torch.round(uy)
    peak = (xs == cx) & (ys == cy) & vis
    heat = torch.where(peak, torch.ones_like(heat), heat)
    near = ((xs - cx).abs() <= 1) & ((ys - cy).abs() <= 1) & vis
    off = torch.stack([(ux - xs).expand(n, h, w), (uy - ys).expand(n, h, w)], 1)
    return heat[:, None], off, near[:, None].float(), peak[:, None].float()


def detector_loss(model: GripperNet, batch) -> tuple[torch.Tensor, dict]:
    """Penalty-reduced focal loss on the heatmap + L1 on the offsets near the point."""
    images, heat, off, near, peak = batch
    logits, offsets = model(images)
    p = torch.sigmoid(logits).clamp(1e-4, 1 - 1e-4)
    pos = peak
    neg = 1 - pos
    pos_loss = -(torch.log(p) * (1 - p) ** 2 * pos).sum()
    neg_loss = -(torch.log(1 - p) * p ** 2 * (1 - heat) ** 4 * neg).sum()
    n_pos = pos.sum().clamp(min=1.0)
    focal = (pos_loss + neg_loss) / n_pos
    off_l1 = ((offsets - off).abs() * near).sum() / (2 * near.sum().clamp(min=1.0))
    loss = focal + off_l1
    return loss, {"focal_loss": focal.detach(), "offset_loss": off_l1.detach()}


@dataclass
class Detection:
    x: float
    y: float
    confidence: float

    @property
    def xy(self) -> tuple[float, float]:
        return (self.x, self.y)


def decode(logits: torch.Tensor, offsets: torch.Tensor) -> list[Detection]:
    """The peak of each heatmap (B, 1, h, w) with its sub-cell offset, as pixel detections.

    The confidence is the heatmap's probability mass in the 3 x 3 cells around the peak, capped at
    1: a point between two cells splits its peak over them, the mass stays. Measured with the
    shipped detector on 60 validation episodes (seeds 1050000-1050029, 1060000-1060029 OOD): the
    empty scenes' mass reaches 0.41, the key frames' (the close and release frames and the two
    after each) is at least 0.70; the peak alone overlapped (an earlier detector: 0.29 on an empty
    scene against 0.25 on a key frame).
    """
    b, _, h, w = logits.shape
    prob = torch.sigmoid(logits)
    idx = prob.view(b, -1).argmax(1)
    i, j = idx // w, idx % w
    mass = F.avg_pool2d(prob, 3, stride=1, padding=1, count_include_pad=True) * 9
    conf = mass[torch.arange(b), 0, i, j].clamp(max=1.0)
    ox = offsets[torch.arange(b), 0, i, j]
    oy = offsets[torch.arange(b), 1, i, j]
    ux, uy = j.float() + ox, i.float() + oy
    xs, ys = ux * STRIDE + 0.5, uy * STRIDE + 0.5
    return [Detection(float(x), float(y), float(c)) for x, y, c in zip(xs, ys, conf)]


class GripperDetector:
    """A trained :class:`GripperNet` with its decoding: ``detect(frames) -> [Detection]``."""

    kind = "learned"

    def __init__(self, model: GripperNet, info: dict | None = None):
        self.model = model.eval()
        self.cfg = model.cfg
        self.info = info or {}

    @property
    def image_hw(self) -> tuple[int, int]:
        return tuple(self.cfg.image_hw)

    def _check(self, frames):
        a = np.asarray(frames)
        hw = tuple(a.shape[-3:-1])
        if hw != self.image_hw:
            raise ValueError(f"frames are {hw[0]} x {hw[1]}, this detector was trained at "
                             f"{self.image_hw[0]} x {self.image_hw[1]}: resize the video to that size "
                             f"(cv2.resize) or train a detector at {hw[0]} x {hw[1]}")

    @torch.no_grad()
    def heatmaps(self, frames) -> np.ndarray:
        """(N, h, w) probabilities (sigmoid of the heatmap logits) on the stride-2 grid."""
        self._check(frames)
        logits, _ = self.model(frames_to_tensor(frames))
        return torch.sigmoid(logits)[:, 0].numpy()

    @torch.no_grad()
    def detect(self, frames) -> list[Detection]:
        """One detection (the heatmap's peak) per frame; its confidence says whether to trust it."""
        self._check(frames)
        logits, offsets = self.model(frames_to_tensor(frames))
        return decode(logits, offsets)


# -------------------------------------------------------------------------------------------------
# Training

@dataclass
class DetectorTraining:
    steps: int = 1500
    batch_size: int = 16
    lr: float = 3e-3
    weight_decay: float = 1e-4
    warmup_steps: int = 50
    max_shift: int = 4       # random integer shift of the whole frame, pixels
    jitter: float = 0.15     # brightness / contrast jitter
    seed: int = 0
    threads: int = 1


def notebook_training() -> DetectorTraining:
    """Notebook 04's :class:`DetectorTraining`: the profile's ``labeling.notebook_steps``."""
    return DetectorTraining(steps=int(config.profile().labeling.notebook_steps))


def _augment(frames: torch.Tensor, points: torch.Tensor, visible: torch.Tensor, g: torch.Generator,
             max_shift: int, jitter: float):
    """Flip, shift (edge-replicated) and jitter a batch; the points move with the pixels."""
    n, _, h, w = frames.shape
    frames, points = frames.clone(), points.clone()
    flip = torch.rand(n, generator=g) < 0.5
    frames[flip] = frames[flip].flip(-1)
    points[flip, 0] = (w - 1) - points[flip, 0]
    if max_shift:
        pad = F.pad(frames, (max_shift,) * 4, mode="replicate")
        sh = torch.randint(-max_shift, max_shift + 1, (n, 2), generator=g)
        out = torch.empty_like(frames)
        for k in range(n):
            dx, dy = int(sh[k, 0]), int(sh[k, 1])
            out[k] = pad[k, :, max_shift - dy:max_shift - dy + h, max_shift - dx:max_shift - dx + w]
        frames = out
        points = points + sh.float()
    if jitter:
        gain = 1 + jitter * (2 * torch.rand(n, 1, 1, 1, generator=g) - 1)
        bias = jitter * 0.5 * (2 * torch.rand(n, 1, 1, 1, generator=g) - 1)
        frames = (frames * gain + bias).clamp(0, 1)
    visible = visible & torch.as_tensor(in_view(points.numpy(), (h, w)))
    return frames, points, visible


def train_detector(data: LabelledFrames, cfg: DetectorConfig | None = None,
                   training: DetectorTraining | None = None, run_dir=None, progress: bool = True):
    """Train a :class:`GripperNet` on labelled frames; returns (GripperDetector, ttlib.train.TrainResult).

    ``run_dir``: where the resumable training checkpoint goes (None: none is written).
    """
    from ttlib.train import TrainConfig, fit

    if not isinstance(data, LabelledFrames):
        raise TypeError("pass the frames as a LabelledFrames (from training_frames(episodes))")
    hw = tuple(data.frames.shape[1:3])
    cfg = cfg or DetectorConfig(image_hw=hw)
    tr = training or DetectorTraining()
    if hw != tuple(cfg.image_hw):
        raise ValueError(f"training frames are {hw[0]} x {hw[1]}, the config says {tuple(cfg.image_hw)}")
    h, w = cfg.image_hw
    if h % 4 or w % 4:
        raise ValueError(f"the detector needs a frame size divisible by 4, got {h} x {w}")
    if tr.threads:
        torch.set_num_threads(int(tr.threads))
    images = frames_to_tensor(data.frames)
    pts = torch.as_tensor(np.asarray(data.points, dtype=np.float32))
    vis = torch.as_tensor(np.asarray(data.visible, dtype=bool))
    grid = (h // STRIDE, w // STRIDE)

    def sample(batch_size, g):
        idx = torch.randint(0, len(images), (batch_size,), generator=g)
        im, p, v = _augment(images[idx], pts[idx], vis[idx], g, tr.max_shift, tr.jitter)
        heat, off, near, peak = make_targets(p.numpy(), v.numpy(), grid, cfg.sigma)
        return im, heat, off, near, peak

    config.seed_everything(tr.seed)
    model = GripperNet(cfg)
    tc = TrainConfig(steps=tr.steps, batch_size=tr.batch_size, lr=tr.lr, weight_decay=tr.weight_decay,
                     warmup_steps=tr.warmup_steps, schedule="cosine", seed=tr.seed, bf16=False,
                     log_every=20, desc="gripper detector", progress=progress)
    res = fit(model, detector_loss, sample, tc, run_dir=run_dir,
              config={"detector": cfg.to_dict(), "training": asdict(tr), "frames": int(len(data)),
                      "episode_seeds": [min(data.seeds), max(data.seeds)]},
              device="cpu")
    return GripperDetector(res.model.eval(), {"frames": int(len(data))}), res


def load_detector(path=None) -> GripperDetector:
    """The shipped detector (or the checkpoint at ``path``), loaded with ``weights_only=True``."""
    from ttlib.train import load_checkpoint

    path = Path(path) if path is not None else shipped_detector_path()
    if not path.exists():
        raise FileNotFoundError(f"no gripper detector at {path}: train one with "
                                "ttlib.labeling.detector.ship_detector() (or pass path=...)")
    ckpt = load_checkpoint(path)
    cfg_d = ckpt.get("config", {}).get("detector")
    if cfg_d is None:
        raise ValueError(f"{path} is not a gripper-detector checkpoint (its config has no 'detector')")
    model = GripperNet(DetectorConfig.from_dict(cfg_d))
    model.load_state_dict(ckpt["model"])
    info = {"path": config.repo_relative(path), "step": ckpt.get("step")}
    jpath = path.with_suffix(".json")
    if jpath.exists():
        info["provenance"] = json.loads(jpath.read_text())
    return GripperDetector(model, info)


_CACHE: dict = {}


def default_detector() -> GripperDetector:
    """The shipped detector, loaded once per process."""
    key = str(shipped_detector_path())
    if key not in _CACHE:
        _CACHE[key] = load_detector()
    return _CACHE[key]


def detection_errors(detector, data: LabelledFrames) -> dict:
    """Pixel errors of a detector on labelled frames where the gripper is in view, and its
    confidence on frames where it is not."""
    dets = []
    for k in range(0, len(data), 64):
        dets += detector.detect(data.frames[k:k + 64])
    xy = np.array([d.xy for d in dets])
    conf = np.array([d.confidence for d in dets])
    vis = np.asarray(data.visible, dtype=bool)
    err = np.linalg.norm(xy - np.asarray(data.points), axis=1)[vis]
    return {"median_px": float(np.median(err)) if len(err) else math.nan,
            "p90_px": float(np.percentile(err, 90)) if len(err) else math.nan,
            "frames": int(vis.sum()),
            "confidence_visible_median": float(np.median(conf[vis])) if vis.any() else math.nan,
            "confidence_hidden_max": float(conf[~vis].max()) if (~vis).any() else math.nan}


def ship_detector(train_folder=None, val_folder=None, target=None, run_dir=None,
                  training: DetectorTraining | None = None, n_frames: int = 450) -> dict:
    """Train the course's detector and ship it (weights only, fp32, with its provenance JSON).

    The function a ``reproduce`` stage calls: ``train_folder`` holds the training demonstrations
    (default ``runs/labeling/train``, record it with ``python -m ttlib data record --episodes 60
    --seeds 20000:21000 --out runs/labeling/train``), ``val_folder`` held-out ones for the
    detection error written into the provenance (default: the shipped sample's OOD episodes, whose
    seeds are never trained on).
    """
    from ttlib.data.episodes import load_folder, sample_episodes_dir
    from ttlib.train import load_checkpoint, save_checkpoint, update_metrics

    train_folder = Path(train_folder or config.RUNS / "labeling" / "train")
    data = training_frames(load_folder(train_folder, ood=False), n_frames=n_frames)
    run_dir = Path(run_dir or config.RUNS / "labeling" / "detector")
    det, res = train_detector(data, training=training, run_dir=run_dir)
    val_eps = (load_folder(val_folder) if val_folder is not None
               else load_folder(sample_episodes_dir(), ood=True))
    val = training_frames(val_eps, n_frames=10 ** 6, seed=1)
    metrics = {f"val_{k}": v for k, v in detection_errors(det, val).items()}
    metrics.update(train_wall_time_s=res.wall_time_s, train_frames=int(len(data)),
                   train_episodes=len(data.seeds), val_episodes=len(val_eps))
    target = Path(target or shipped_detector_path())
    ckpt = load_checkpoint(res.checkpoint)
    from ttlib.labeling.classical import build_template

    # the classical baseline's template, cut from the same frames, travels with the weights
    slim = {**ckpt, "optimizer": None, "ema": None,
            "template": torch.from_numpy(build_template(data))}
    save_checkpoint(target, slim)
    target.with_suffix(".json").write_text(res.checkpoint.with_suffix(".json").read_text())
    update_metrics(target, metrics)
    _CACHE.pop(str(target), None)
    return {"checkpoint": config.repo_relative(target), "wall_time_s": res.wall_time_s, **metrics}


TRAIN_FOLDER = "labeling/train"      # under runs/
TRAIN_EPISODES, TRAIN_SEEDS = 60, "20000:21000"   # 57 of them give the 450 frames


def reproduce_stage(args) -> dict:
    """Record the detector's training demonstrations (runs/labeling/train, resumable) and train and
    ship data_samples/checkpoints/labeling_detector: the function a ``reproduce`` stage calls."""
    from ttlib.sim.recorder import main_record

    out = config.RUNS / TRAIN_FOLDER
    rc = main_record(["--episodes", str(TRAIN_EPISODES), "--seeds", TRAIN_SEEDS, "--out", str(out),
                      "--workers", str(getattr(args, "workers", 1))])
    if rc:
        raise RuntimeError("recording the gripper detector's training demonstrations failed")
    return ship_detector(out)


def main(argv=None) -> int:
    """``python -m ttlib.labeling.detector [--workers W]``: the reproduce stage on its own."""
    import argparse

    ap = argparse.ArgumentParser(prog="python -m ttlib.labeling.detector", description=reproduce_stage.__doc__)
    ap.add_argument("--workers", type=int, default=1)
    info = reproduce_stage(ap.parse_args(argv))
    print(json.dumps(info, indent=1))
    return 0


if __name__ == "__main__":
    import sys

    sys.exit(main(sys.argv[1:]))
