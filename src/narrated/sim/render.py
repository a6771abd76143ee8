"""Rendering a scene: `View` (image, segmentation, per-object pixel boxes) and `render_view`."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from narrated.sim.camera import Camera


@dataclass
class View:
    """One render of the scene.

    Attributes:
        rgb: (H, W, 3) uint8 image.
        segmentation: (H, W) int32 body id per pixel (-1 background), or None.
        boxes: {handle: (x1, y1, x2, y2)} tight pixel boxes of each visible object (x2, y2 exclusive).
        labels: {handle: label} for the objects in `boxes`.
    """

    rgb: np.ndarray
    segmentation: np.ndarray | None
    boxes: dict[int, tuple[float, float, float, float]]
    labels: dict[int, str]

    @property
    def image_size(self) -> tuple[int, int]:
        """(width, height)."""
        return self.rgb.shape[1], self.rgb.shape[0]


def render_view(p, client: int, camera: Camera, objects: dict, segmentation: bool = True) -> View:
    """Render the scene of PyBullet client `client` with TinyRenderer (CPU, headless) through `camera`.

    Args:
        p: the pybullet module.
        client: the physics client id.
        camera: the camera.
        objects: {handle: `narrated.sim.scene.SceneObject`} whose boxes and labels are reported.
        segmentation: also compute the segmentation mask and per-object boxes.
    """
    flags = 0 if segmentation else p.ER_NO_SEGMENTATION_MASK
    _, _, rgba, _, mask = p.getCameraImage(
        camera.width,
        camera.height,
        viewMatrix=camera.view_matrix,
        projectionMatrix=camera.projection_matrix,
        renderer=p.ER_TINY_RENDERER,
        shadow=0,
        flags=flags,
        physicsClientId=client,
    )
    rgb = np.asarray(rgba, dtype=np.uint8).reshape(camera.height, camera.width, 4)[:, :, :3]
    if not segmentation:
        return View(rgb, None, {}, {})
    mask = np.asarray(mask, dtype=np.int32).reshape(camera.height, camera.width)
    boxes = boxes_from_mask(mask, list(objects))
    return View(rgb, mask, boxes, {h: objects[h].label for h in boxes})


def boxes_from_mask(mask: np.ndarray, handles: list[int]) -> dict[int, tuple[float, float, float, float]]:
    """Tight pixel boxes (x1, y1, x2, y2), x2/y2 exclusive, of each handle visible in a segmentation mask."""
    boxes = {}
    for handle in handles:
        hit = mask == handle
        rows = np.flatnonzero(hit.any(axis=1))
        if rows.size == 0:
            continue
        cols = np.flatnonzero(hit.any(axis=0))
        boxes[handle] = (float(cols[0]), float(rows[0]), float(cols[-1] + 1), float(rows[-1] + 1))
    return boxes
