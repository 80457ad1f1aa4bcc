"""The fixed camera that films every episode, and the pinhole maths that maps 3D points to pixels.

The camera stands across the table from the robot, 1.25 m from the middle of the workspace, looking
down steeply (about 64 degrees) through a long lens (16 degrees vertical field of view), and frames
the workspace tightly: at 64 x 96 a 5 cm block spans about 10 to 13 pixels, and the gripper stays in
view while it carries a block (it leaves the top edge only above the far corners). The long lens
keeps the arm, which comes much nearer to the camera than the blocks, from filling the picture. Seen in its image:

* image right is world +y, image left is world -y;
* "in front of" means nearer to the camera (world +x, lower in the image), "behind" further away
  (towards the robot's base, higher in the image).

The view and projection matrices are the OpenGL ones pybullet renders with; they are built here in
NumPy so that :meth:`Camera.project` is a pure function (a learner's exercise in notebook 00).
Pixel coordinates: ``x`` to the right, ``y`` down, with pixel centres at integer coordinates, so
``frame[round(y), round(x)]`` is the pixel a point lands in. pybullet's software renderer does not
sample pixel centres: measured on flat markers (at 64 x 96 up to 640 x 960), column i shows the
image-plane point i / W from the left edge and row j the point (j + 1) / H from the top (it draws
bottom-up and flips). The principal point is therefore (W / 2, H / 2 - 1), which is what makes a
projected point land on the rendered one (tests/test_sim_camera.py checks it).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

DEFAULT_EYE = (1.05, 0.0, 1.17)
DEFAULT_TARGET = (0.50, 0.0, 0.05)
DEFAULT_FOV_Y = 16.0      # vertical field of view, degrees (the horizontal one follows from W / H)


def look_at(eye, target, up=(0.0, 0.0, 1.0)) -> np.ndarray:
    """4 x 4 OpenGL view matrix (world -> camera; camera looks down its -z), as gluLookAt."""
    eye, target, up = (np.asarray(v, dtype=float) for v in (eye, target, up))
    f = target - eye
    f /= np.linalg.norm(f)
    s = np.cross(f, up)
    s /= np.linalg.norm(s)
    u = np.cross(s, f)
    m = np.eye(4)
    m[0, :3], m[1, :3], m[2, :3] = s, u, -f
    m[:3, 3] = -m[:3, :3] @ eye
    return m


def perspective(fov_y_deg: float, aspect: float, near: float, far: float) -> np.ndarray:
    """4 x 4 OpenGL projection matrix, as gluPerspective (and pybullet's computeProjectionMatrixFOV)."""
    t = 1.0 / np.tan(np.radians(fov_y_deg) / 2)
    m = np.zeros((4, 4))
    m[0, 0], m[1, 1] = t / aspect, t
    m[2, 2] = (far + near) / (near - far)
    m[2, 3] = 2 * far * near / (near - far)
    m[3, 2] = -1.0
    return m


@dataclass(frozen=True)
class Camera:
    """A pinhole camera: where it stands, where it looks, its field of view and image size (H, W)."""

    image_hw: tuple[int, int] = (64, 96)
    eye: tuple[float, float, float] = DEFAULT_EYE
    target: tuple[float, float, float] = DEFAULT_TARGET
    fov_y: float = DEFAULT_FOV_Y
    near: float = 0.05
    far: float = 3.0

    @property
    def height(self) -> int:
        return int(self.image_hw[0])

    @property
    def width(self) -> int:
        return int(self.image_hw[1])

    @property
    def view(self) -> np.ndarray:
        """OpenGL view matrix (4 x 4, world -> camera)."""
        return look_at(self.eye, self.target)

    @property
    def projection(self) -> np.ndarray:
        """OpenGL projection matrix (4 x 4)."""
        return perspective(self.fov_y, self.width / self.height, self.near, self.far)

    @property
    def intrinsics(self) -> np.ndarray:
        """3 x 3 pinhole matrix K in pixels (OpenCV convention: x right, y down, z forward)."""
        fy = (self.height / 2) / np.tan(np.radians(self.fov_y) / 2)
        fx = fy  # square pixels: the aspect ratio is carried by the image width
        return np.array([[fx, 0.0, self.width / 2],
                         [0.0, fy, self.height / 2 - 1.0],
                         [0.0, 0.0, 1.0]])

    @property
    def extrinsics(self) -> np.ndarray:
        """4 x 4 world -> camera transform in the OpenCV convention (y down, z forward)."""
        flip = np.diag([1.0, -1.0, -1.0, 1.0])
        return flip @ self.view

    def project(self, point_3d) -> tuple[float, float]:
        """The pixel ``(x, y)`` where a world point lands (pixel centres at integers).

        Accepts one point (3,) or many (N, 3); for many it returns an (N, 2) array.
        """
        pts = np.asarray(point_3d, dtype=float)
        one = pts.ndim == 1
        pts = np.atleast_2d(pts)
        cam = (self.extrinsics @ np.c_[pts, np.ones(len(pts))].T)[:3]
        uv = (self.intrinsics @ cam)
        xy = (uv[:2] / uv[2]).T
        return (float(xy[0, 0]), float(xy[0, 1])) if one else xy

    def depth_of(self, point_3d) -> float:
        """Distance of a point in front of the camera, along its optical axis (metres)."""
        return float((self.extrinsics @ np.r_[np.asarray(point_3d, dtype=float), 1.0])[2])

    def table_axes(self) -> dict[str, np.ndarray]:
        """Unit vectors on the table plane for the relations, as the image shows them.

        ``right``: image right; ``front``: towards the camera (lower in the image).
        """
        right = self.extrinsics[0, :3].copy()
        right[2] = 0.0
        right /= np.linalg.norm(right)
        front = np.asarray(self.eye, dtype=float) - np.asarray(self.target, dtype=float)
        front[2] = 0.0
        front /= np.linalg.norm(front)
        return {"right": right, "left": -right, "front": front, "behind": -front}

    def render(self, client: int, segmentation: bool = False):
        """Render with pybullet's software renderer: (H, W, 3) uint8, and the (H, W) int mask."""
        import pybullet as p

        flags = 0 if segmentation else p.ER_NO_SEGMENTATION_MASK
        _, _, rgba, _, seg = p.getCameraImage(
            self.width, self.height, viewMatrix=self.view.T.ravel().tolist(),
            projectionMatrix=self.projection.T.ravel().tolist(), renderer=p.ER_TINY_RENDERER,
            shadow=0, flags=flags, physicsClientId=client)
        rgb = np.asarray(rgba, dtype=np.uint8).reshape(self.height, self.width, 4)[..., :3].copy()
        if segmentation:
            return rgb, np.asarray(seg, dtype=np.int32).reshape(self.height, self.width)
        return rgb

    def to_dict(self) -> dict:
        """Plain data for an episode file: everything needed to project points again."""
        return {"image_hw": [self.height, self.width], "eye": list(map(float, self.eye)),
                "target": list(map(float, self.target)), "fov_y": float(self.fov_y),
                "near": float(self.near), "far": float(self.far),
                "intrinsics": self.intrinsics.tolist(), "extrinsics": self.extrinsics.tolist(),
                "view": self.view.tolist(), "projection": self.projection.tolist()}

    @staticmethod
    def from_dict(d: dict) -> "Camera":
        return Camera(tuple(d["image_hw"]), tuple(d["eye"]), tuple(d["target"]), float(d["fov_y"]),
                      float(d["near"]), float(d["far"]))
