"""What the policy sees: the object-factorized state, the RGB image, and the goal features, with named slices.

The object observation is float32, laid out as (`ObjectLayout` names each part)::

    subject box (5) | reference box (5) | offset (4) | step one-hot (T + 1) | goal (G)

A box is (centre x, centre y, width, height) / image size and a visible flag (`box_features`), in the
`workspace_camera`'s 128 x 128 image. The offset is the reference-minus-subject offset on the table
(`offset_features`), coarse and fine. The goal part is empty for the "in" task (``PlaceObject-v0``,
20 features) and, for the six-relation task, either the relation's one-hot (6, ``goal_encoding="onehot"``)
or the reward detector's relation embedding of the instruction (``goal_encoding="embedding"``).

The RGB observation is a dict: ``"rgb"`` (72 x 72 x 3 uint8, the `observation_camera`'s view rendered
at `RGB_SUPERSAMPLE` times the size and area-averaged), ``"step"`` (the one-hot) and, for the
six-relation task, ``"goal"``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from gymnasium import spaces

from narrated.goals import RELATIONS
from narrated.policy.envs.tasks import EPISODE_STEPS, HOLD_HEIGHT

OBS_IMAGE_SIZE = 72
#: The RGB observation is rendered at this multiple of `OBS_IMAGE_SIZE` and area-averaged (1: no anti-aliasing).
RGB_SUPERSAMPLE = 2
RGB_RENDER_SIZE = OBS_IMAGE_SIZE * RGB_SUPERSAMPLE
BOX_RENDER_SIZE = 128
#: Scales (m) of the coarse and fine reference-minus-subject offset features (`offset_features`).
OFFSET_COARSE, OFFSET_FINE = 0.4, 0.05
BOX_FEATURES = 5
#: Index of the visible flag inside a box's features.
VISIBLE = 4
OFFSET_FEATURES = 4
STEP_FEATURES = EPISODE_STEPS + 1
GOAL_ENCODINGS = ("onehot", "embedding")


@dataclass(frozen=True)
class ObjectLayout:
    """Named slices of the object observation; `goal` has `goal_features` entries (0 for the "in" task)."""

    goal_features: int = 0

    subject = slice(0, BOX_FEATURES)
    reference = slice(BOX_FEATURES, 2 * BOX_FEATURES)
    offset = slice(2 * BOX_FEATURES, 2 * BOX_FEATURES + OFFSET_FEATURES)
    step = slice(2 * BOX_FEATURES + OFFSET_FEATURES, 2 * BOX_FEATURES + OFFSET_FEATURES + STEP_FEATURES)

    @property
    def goal(self) -> slice:
        return slice(self.step.stop, self.step.stop + self.goal_features)

    @property
    def size(self) -> int:
        return self.step.stop + self.goal_features


#: Features of the "in" task's object observation (no goal part).
OBJECT_FEATURES = ObjectLayout().size


def relation_one_hot(relation: str) -> np.ndarray:
    """The relation's one-hot over `narrated.goals.RELATIONS`."""
    one_hot = np.zeros(len(RELATIONS), dtype=np.float32)
    one_hot[RELATIONS.index(relation)] = 1.0
    return one_hot


def observation_space(obs_mode: str, goal_features: int = 0, goal_bound: float = 1.0) -> spaces.Space:
    """The observation space of an observation mode ("object" or "rgb"), with `goal_features` goal entries."""
    step = spaces.Box(0.0, 1.0, shape=(STEP_FEATURES,), dtype=np.float32)
    if obs_mode == "object":
        layout = ObjectLayout(goal_features)
        low, high = np.zeros(layout.size, dtype=np.float32), np.ones(layout.size, dtype=np.float32)
        low[layout.offset] = -1.0
        low[layout.goal], high[layout.goal] = -goal_bound, goal_bound
        return spaces.Box(low, high, dtype=np.float32)
    if obs_mode == "rgb":
        image = spaces.Box(0, 255, shape=(OBS_IMAGE_SIZE, OBS_IMAGE_SIZE, 3), dtype=np.uint8)
        parts = {"rgb": image, "step": step}
        if goal_features:
            parts["goal"] = spaces.Box(-goal_bound, goal_bound, shape=(goal_features,), dtype=np.float32)
        return spaces.Dict(parts)
    raise ValueError(f"obs_mode must be 'object' or 'rgb', got {obs_mode!r}")


def workspace_camera(width: int, height: int):
    """The boxes' camera: behind the default one, higher, looking at the workspace (sees 0-23 cm up)."""
    from narrated.sim.camera import Camera

    return Camera(width, height, eye=(0.7, 0.0, 0.6), target=(0.0, 0.0, 0.08), fov=45.0)


def observation_camera(width: int, height: int):
    """The RGB observation's camera: higher and narrower than the workspace camera, the region filling the view.

    Chosen by a grid search for the most pixels per cm (~1.2 on the table, ~1.4 at the hold height)
    with the region plus container margins seen at the table and the hold height, from the robot's
    opposite side so the held subject stays in front of the arm (``benchmarks/rgb_camera_search.py``).
    """
    from narrated.sim.camera import Camera

    return Camera(width, height, eye=(0.55, 0.0, 1.15), target=(-0.1, 0.0, 0.1), fov=26.0)


def area_average(rgb: np.ndarray, factor: int) -> np.ndarray:
    """A uint8 (H, W, 3) image shrunk `factor` times in each direction by averaging each factor x factor block."""
    if factor == 1:
        return rgb
    height, width = rgb.shape[0] // factor, rgb.shape[1] // factor
    blocks = rgb.astype(np.float32).reshape(height, factor, width, factor, 3)
    return np.rint(blocks.mean(axis=(1, 3))).astype(np.uint8)


def offset_features(subject: np.ndarray, reference: np.ndarray, camera) -> np.ndarray:
    """The reference-minus-subject offset on the table (x, y), coarse (/ `OFFSET_COARSE`) and fine (/ `OFFSET_FINE`).

    Read from the two box features and the camera's calibration: the subject's box centre is cast onto
    the plane of the hold height (the robot knows where it holds); the reference's footprint centre is
    estimated from its box without knowing its height (`container_footprint_centre`). In the image the
    held subject is seen ~20 cm above the reference, a parallax of ~0.2 of the image that changes across
    the workspace, so the raw box centres hide the centimetre offsets the last moves need. Zeros unless
    both boxes are visible; fine offsets clipped to +-1.
    """
    if not (subject[VISIBLE] and reference[VISIBLE]):
        return np.zeros(OFFSET_FEATURES, dtype=np.float32)
    size = np.array([camera.width, camera.height])
    held = _plane_point(camera, subject[:2] * size, HOLD_HEIGHT)[:2]
    target = container_footprint_centre(reference, camera)
    offset = target - held
    return np.concatenate([offset / OFFSET_COARSE, np.clip(offset / OFFSET_FINE, -1.0, 1.0)]).astype(np.float32)


def container_footprint_centre(container: np.ndarray, camera) -> np.ndarray:
    """Where on the table (x, y) the centre of an object standing on it is, from its box features alone.

    The box's bottom edge is the object's nearest point on the table (the camera looks down at it),
    so casting the bottom-centre pixel onto z = 0 gives a point of its footprint's near side, wherever
    its walls end; the footprint centre lies half its extent farther along the horizontal viewing
    direction, with the extent read from the box's width cast at the same row (square and round
    footprints extend as far in depth as across, at any yaw). No height is assumed: casting the box
    centre onto one fixed plane at 1.8 cm (the previous feature) was off by ~1 cm for a
    container taller than the training ones (the 5 cm basket; 0.5 cm for the 2.5 cm bowl).
    """
    size = np.array([camera.width, camera.height])
    (cx, cy), (w, h) = container[:2] * size, container[2:4] * size
    bottom = cy + h / 2
    near = _plane_point(camera, (cx, bottom), 0.0)[:2]
    left, right = (_plane_point(camera, (cx + side * w / 2, bottom), 0.0)[:2] for side in (-1, 1))
    view = near - np.asarray(camera.eye, float)[:2]
    return near + view / np.linalg.norm(view) * np.linalg.norm(right - left) / 2


def _plane_point(camera, pixel, height: float) -> np.ndarray:
    origin, direction = camera.pixel_to_ray(pixel)
    return origin + direction * ((height - origin[2]) / direction[2])


def project_box(camera, corners: np.ndarray) -> tuple[float, float, float, float] | None:
    """The pixel box (x1, y1, x2, y2) of world points (N, 3) seen by `camera`, clipped; None if outside."""
    pixels = camera.world_to_pixel(corners)
    x1, y1 = np.clip(pixels.min(axis=0), 0.0, (camera.width, camera.height))
    x2, y2 = np.clip(pixels.max(axis=0), 0.0, (camera.width, camera.height))
    if x2 - x1 <= 0.0 or y2 - y1 <= 0.0:
        return None
    return float(x1), float(y1), float(x2), float(y2)


def box_features(box: tuple[float, float, float, float] | None, image_size: tuple[int, int]) -> np.ndarray:
    """(centre x, centre y, width, height) / image size and a visible flag; zeros when not visible."""
    if box is None:
        return np.zeros(BOX_FEATURES, dtype=np.float32)
    width, height = image_size
    x1, y1, x2, y2 = box
    return np.array([(x1 + x2) / 2 / width, (y1 + y2) / 2 / height, (x2 - x1) / width, (y2 - y1) / height, 1.0],
                    dtype=np.float32)
