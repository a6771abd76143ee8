"""The fixed camera of the tabletop world, and world <-> pixel helpers.

World frame: the table top is the plane z = 0, its centre the origin. The robot stands on the far
side of the table (negative x) facing the teacher; the teacher and the camera stand on the near side
(positive x). The camera looks down at the workspace from the teacher's side and above:

* eye ``(0.42, 0.0, 0.40)`` m, target ``(0.0, 0.0, 0.0)``, up ``+z``;
* vertical field of view 45 degrees, square pixels, near 0.05 m, far 3 m;
* image ``width x height`` pixels (128 x 128 by default), pixel (0, 0) top-left, x right, y down.

Seen from there, the camera's right is world +y and "away from the camera" is world -x. Relations
such as "left of" and "behind" are defined in this viewer frame (see `narrated.sim.relations`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np


@dataclass(frozen=True)
class Camera:
    """A pinhole camera with PyBullet's OpenGL conventions.

    Attributes:
        width: image width in pixels.
        height: image height in pixels.
        eye: camera position in world coordinates (m).
        target: point the camera looks at (m).
        up: world up vector.
        fov: vertical field of view in degrees.
        near: near clipping plane (m).
        far: far clipping plane (m).
    """

    width: int = 128
    height: int = 128
    eye: tuple[float, float, float] = (0.42, 0.0, 0.40)
    target: tuple[float, float, float] = (0.0, 0.0, 0.0)
    up: tuple[float, float, float] = (0.0, 0.0, 1.0)
    fov: float = 45.0
    near: float = 0.05
    far: float = 3.0
    _view: np.ndarray = field(init=False, repr=False, compare=False)
    _projection: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "_view", _look_at(self.eye, self.target, self.up))
        object.__setattr__(self, "_projection", _perspective(self.fov, self.width / self.height, self.near, self.far))

    @property
    def view_matrix(self) -> list[float]:
        """Column-major 4x4 view matrix, as `pybullet.getCameraImage` takes it."""
        return self._view.T.reshape(-1).tolist()

    @property
    def projection_matrix(self) -> list[float]:
        """Column-major 4x4 projection matrix, as `pybullet.getCameraImage` takes it."""
        return self._projection.T.reshape(-1).tolist()

    @property
    def intrinsics(self) -> np.ndarray:
        """3x3 pinhole intrinsics K (pixels): fx = fy = (H/2) / tan(fov/2), principal point at the centre."""
        focal = (self.height / 2) / math.tan(math.radians(self.fov) / 2)
        return np.array([[focal, 0.0, self.width / 2], [0.0, focal, self.height / 2], [0.0, 0.0, 1.0]])

    @property
    def right(self) -> np.ndarray:
        """The camera's right direction projected onto the table plane (unit, world frame)."""
        forward = self.forward  # right = forward x up, with up = +z
        return np.array([forward[1], -forward[0], 0.0])

    @property
    def forward(self) -> np.ndarray:
        """The horizontal direction away from the camera on the table plane (unit, world frame)."""
        direction = np.asarray(self.target, float) - np.asarray(self.eye, float)
        direction[2] = 0.0
        return direction / np.linalg.norm(direction)

    def world_to_pixel(self, points) -> np.ndarray:
        """Project world points (N, 3) or (3,) to pixel coordinates (N, 2) or (2,), x right, y down."""
        points = np.asarray(points, dtype=float)
        single = points.ndim == 1
        homogeneous = np.c_[points.reshape(-1, 3), np.ones(len(points.reshape(-1, 3)))]
        clip = homogeneous @ self._view.T @ self._projection.T
        ndc = clip[:, :3] / clip[:, 3:4]
        pixels = np.c_[(ndc[:, 0] + 1) / 2 * self.width, (1 - ndc[:, 1]) / 2 * self.height]
        return pixels[0] if single else pixels

    def pixel_to_ray(self, pixel) -> tuple[np.ndarray, np.ndarray]:
        """The world ray (origin, unit direction) through a pixel (x right, y down)."""
        x, y = float(pixel[0]), float(pixel[1])
        ndc = np.array([2 * x / self.width - 1, 1 - 2 * y / self.height, 1.0, 1.0])
        inverse = np.linalg.inv(self._projection @ self._view)
        far_point = inverse @ ndc
        far_point = far_point[:3] / far_point[3]
        origin = np.asarray(self.eye, float)
        direction = far_point - origin
        return origin, direction / np.linalg.norm(direction)

    def pixel_to_table(self, pixel) -> np.ndarray:
        """The point of the table plane z = 0 seen at a pixel."""
        origin, direction = self.pixel_to_ray(pixel)
        if abs(direction[2]) < 1e-9:
            raise ValueError(f"pixel {tuple(pixel)} looks parallel to the table")
        return origin + direction * (-origin[2] / direction[2])

    def resized(self, width: int, height: int) -> Camera:
        """The same camera with another image size."""
        return Camera(width, height, self.eye, self.target, self.up, self.fov, self.near, self.far)


def fit_fov(eye, target, points, aspect: float, margin: float = 0.05, up=(0.0, 0.0, 1.0)) -> float:
    """The vertical field of view (degrees) of a camera at `eye` looking at `target` that just sees `points`.

    Args:
        eye: camera position (m).
        target: the point it looks at (m).
        points: world points (N, 3) that must project inside the image, all in front of the camera.
        aspect: image width / height.
        margin: extra fraction of the half-extent left around the farthest point.
        up: world up vector.
    """
    view = _look_at(eye, target, up)
    local = np.c_[np.asarray(points, float), np.ones(len(points))] @ view.T
    depth = -local[:, 2]
    if (depth <= 0).any():
        raise ValueError("every point must lie in front of the camera")
    half = max(np.max(np.abs(local[:, 1]) / depth), np.max(np.abs(local[:, 0]) / depth) / aspect)
    return math.degrees(2 * math.atan(half * (1 + margin)))


def _look_at(eye, target, up) -> np.ndarray:
    eye, target, up = (np.asarray(v, dtype=float) for v in (eye, target, up))
    forward = target - eye
    forward /= np.linalg.norm(forward)
    side = np.cross(forward, up)
    side /= np.linalg.norm(side)
    true_up = np.cross(side, forward)
    view = np.eye(4)
    view[0, :3], view[1, :3], view[2, :3] = side, true_up, -forward
    view[:3, 3] = -view[:3, :3] @ eye
    return view


def _perspective(fov: float, aspect: float, near: float, far: float) -> np.ndarray:
    focal = 1.0 / math.tan(math.radians(fov) / 2)
    return np.array(
        [
            [focal / aspect, 0.0, 0.0, 0.0],
            [0.0, focal, 0.0, 0.0],
            [0.0, 0.0, (far + near) / (near - far), 2 * far * near / (near - far)],
            [0.0, 0.0, -1.0, 0.0],
        ]
    )
