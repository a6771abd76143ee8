"""Spatial features of a box, as in CMN (Hu et al.): corners mapped to [-1, 1], the relative area, and
optionally width and height (also in [0, 2] units of the image)."""

from __future__ import annotations

import numpy as np

from narrated.errors import NarratedError

#: Tolerance (pixels) for boxes that poke out of the image by rounding.
EDGE_TOLERANCE = 0.5


class BoxError(NarratedError, ValueError):
    """A box is not usable: NaN, zero or negative area, or outside the image."""


def check_boxes(boxes, image_size: tuple[int, int], clip: bool = False) -> np.ndarray:
    """Validate (N, 4) or (4,) pixel boxes ``(x1, y1, x2, y2)``; return them as a float64 (N, 4) array.

    Args:
        boxes: pixel boxes, x right, y down.
        image_size: (width, height) of the image they are in.
        clip: clip boxes to the image instead of rejecting those outside it (a box entirely outside
            is still rejected).

    Raises:
        BoxError: NaN/inf, zero or negative width/height, or (without `clip`) a box outside the image.
    """
    width, height = _image_size(image_size)
    array = np.asarray(boxes, dtype=np.float64)
    if array.ndim == 1:
        array = array[None]
    if array.ndim != 2 or array.shape[1] != 4:
        raise BoxError(f"boxes must be (x1, y1, x2, y2) or an (N, 4) array, got shape {array.shape}")
    if not np.isfinite(array).all():
        raise BoxError(f"boxes contain NaN or infinity: {array[~np.isfinite(array).all(axis=1)][:3].tolist()}")
    if clip:
        array = array.copy()
        array[:, [0, 2]] = array[:, [0, 2]].clip(0, width)
        array[:, [1, 3]] = array[:, [1, 3]].clip(0, height)
    else:
        outside = (
            (array[:, 0] < -EDGE_TOLERANCE) | (array[:, 1] < -EDGE_TOLERANCE)
            | (array[:, 2] > width + EDGE_TOLERANCE) | (array[:, 3] > height + EDGE_TOLERANCE)
        )
        if outside.any():
            raise BoxError(f"boxes outside the {width}x{height} image: {array[outside][:3].tolist()}")
    degenerate = (array[:, 2] <= array[:, 0]) | (array[:, 3] <= array[:, 1])
    if degenerate.any():
        raise BoxError(f"boxes with zero or negative area (need x2 > x1, y2 > y1): {array[degenerate][:3].tolist()}")
    return array


def _image_size(image_size) -> tuple[float, float]:
    if isinstance(image_size, str | bytes):  # "64" would unpack to (6, 4)
        raise BoxError(f"image_size must be (width, height) numbers, got the string {image_size!r}")
    try:
        width, height = (float(v) for v in image_size)
    except (TypeError, ValueError) as error:
        raise BoxError(f"image_size must be (width, height), got {image_size!r}") from error
    if not (np.isfinite(width) and np.isfinite(height) and width > 0 and height > 0):
        raise BoxError(f"image_size must be a finite positive (width, height), got {image_size!r}")
    return width, height


def feature_size(with_size: bool) -> int:
    """Length of one box's feature vector."""
    return 7 if with_size else 5


def spatial_features(boxes, image_size: tuple[int, int], with_size: bool = True, clip: bool = False) -> np.ndarray:
    """CMN spatial features of boxes: ``[x1, y1, x2, y2]`` in [-1, 1], area / image area, (w, h).

    Args:
        boxes: (N, 4) or (4,) pixel boxes.
        image_size: (width, height).
        with_size: append width and height (``2 w / W``, ``2 h / H``), as the paper's variant does.
        clip: clip boxes to the image rather than rejecting them (see `check_boxes`).

    Returns:
        float32 (N, 5) or (N, 7).
    """
    array = check_boxes(boxes, image_size, clip=clip)
    width, height = _image_size(image_size)
    scale = np.array([width, height, width, height])
    corners = array / scale * 2 - 1
    w = (array[:, 2] - array[:, 0]) / width
    h = (array[:, 3] - array[:, 1]) / height
    parts = [corners, (w * h)[:, None]]
    if with_size:
        parts.append(np.stack([2 * w, 2 * h], axis=1))
    return np.concatenate(parts, axis=1).astype(np.float32)
