"""The classical baseline: find the gripper by template matching (OpenCV), no network.

The template is the mean appearance of the gripper around its point (link 11, between the
fingertips), averaged over labelled training frames at the moments the detector is asked about
(the close and release frames): the dark hand above the point, the grasped block (of random colour,
so averaged to a neutral blob) at it. ``cv2.matchTemplate`` with normalised cross-correlation
(``TM_CCOEFF_NORMED``) scores every position; the best one, refined to sub-pixel by a parabola
through its neighbours, is the detection and its score (in [-1, 1]) the confidence.

What it misses, by construction: a fixed template cannot follow the gripper's turn (a cube is
grasped at the cube's yaw), the arm's changing pose or a hand cut off by the image's edge; on the
still frames of a grasp its best match then jumps (the pipeline's spread rule rejects that), or it
settles on the wrong part of the arm and stays there (nothing rejects that). Its score hardly
tells an empty scene from the gripper (see ``pipeline.default_filters``).
"""
from __future__ import annotations

import numpy as np

from ttlib.labeling.detector import Detection, LabelledFrames

TEMPLATE_HALF = (6, 8)   # half height, half width: a 13 x 17 px window, about the hand's size at 64 x 96


def _pad(frames: np.ndarray, half) -> np.ndarray:
    hy, hx = half
    return np.pad(frames, ((0, 0), (hy, hy), (hx, hx), (0, 0)), mode="edge")


def build_template(data: LabelledFrames, half=TEMPLATE_HALF) -> np.ndarray:
    """The mean (2 hy + 1, 2 hx + 1, 3) float32 patch centred on the gripper's point (rounded)."""
    hy, hx = half
    frames = _pad(np.asarray(data.frames), half)
    patches = []
    for f, (x, y), v in zip(frames, data.points, data.visible):
        if not v:
            continue
        cx, cy = int(round(float(x))) + hx, int(round(float(y))) + hy
        patches.append(f[cy - hy:cy + hy + 1, cx - hx:cx + hx + 1].astype(np.float32))
    if not patches:
        raise ValueError("no frame shows the gripper: pass labelled frames with visible points")
    return np.mean(patches, axis=0).astype(np.float32)


def _subpixel(score: np.ndarray, i: int, j: int) -> tuple[float, float]:
    """Parabola vertex through the peak and its two neighbours, per axis (0 at the border)."""
    def vertex(a, b, c):
        d = a - 2 * b + c
        return 0.0 if d >= 0 else float(np.clip(0.5 * (a - c) / d, -0.5, 0.5))

    h, w = score.shape
    dx = vertex(score[i, j - 1], score[i, j], score[i, j + 1]) if 0 < j < w - 1 else 0.0
    dy = vertex(score[i - 1, j], score[i, j], score[i + 1, j]) if 0 < i < h - 1 else 0.0
    return dx, dy


class TemplateDetector:
    """``detect(frames) -> [Detection]`` by normalised cross-correlation with a mean template."""

    kind = "classical"

    def __init__(self, template: np.ndarray, image_hw=(64, 96)):
        self.template = np.asarray(template, dtype=np.float32)
        if self.template.ndim != 3 or self.template.shape[2] != 3:
            raise ValueError(f"the template must be (h, w, 3), got {self.template.shape}")
        self.half = (self.template.shape[0] // 2, self.template.shape[1] // 2)
        self.image_hw = tuple(image_hw)

    @classmethod
    def fit(cls, data: LabelledFrames, half=TEMPLATE_HALF) -> "TemplateDetector":
        return cls(build_template(data, half), tuple(np.shape(data.frames)[1:3]))

    def score_map(self, frame) -> np.ndarray:
        """(H, W) correlation of the template centred at every pixel (the edges padded)."""
        import cv2

        f = _pad(np.asarray(frame)[None], self.half)[0].astype(np.float32)
        return cv2.matchTemplate(f, self.template, cv2.TM_CCOEFF_NORMED)

    def detect(self, frames) -> list[Detection]:
        a = np.asarray(frames)
        if a.ndim == 3:
            a = a[None]
        if tuple(a.shape[1:3]) != self.image_hw:
            raise ValueError(f"frames are {a.shape[1]} x {a.shape[2]}, the template was cut at "
                             f"{self.image_hw[0]} x {self.image_hw[1]}: resize the video to that size")
        out = []
        for f in a:
            s = self.score_map(f)
            i, j = np.unravel_index(int(np.argmax(s)), s.shape)
            dx, dy = _subpixel(s, i, j)
            out.append(Detection(float(j + dx), float(i + dy), float(s[i, j])))
        return out


def load_template_detector(path=None) -> TemplateDetector:
    """The template shipped beside the learned detector (cut from the same training frames)."""
    from pathlib import Path

    import torch

    from ttlib.labeling.detector import shipped_detector_path

    path = Path(path) if path is not None else shipped_detector_path()
    if not path.exists():
        raise FileNotFoundError(f"no detector checkpoint at {path}: train one with "
                                "ttlib.labeling.detector.ship_detector(), or build a template with "
                                "TemplateDetector.fit(training_frames(episodes))")
    ckpt = torch.load(path, map_location="cpu", weights_only=True)
    if "template" not in ckpt:
        raise ValueError(f"{path} holds no template: ship it with ttlib.labeling.detector.ship_detector()")
    hw = tuple(ckpt["config"]["detector"]["image_hw"])
    return TemplateDetector(ckpt["template"].numpy(), hw)
