"""A hand-written geometric rule on the same 2D boxes the relation module sees (the benchmark's ceiling).

It knows what the learned module must discover, and the camera besides (`narrated.sim.camera`): the
middle of a box's bottom edge, where the object meets the table, is back-projected onto the table
plane (`Camera.pixel_to_table`), undoing the perspective; the object's centre is taken half its width
(the back-projected bottom edge's length) farther from the camera, and the simulator's own thresholds
(`narrated.sim.relations.MARGIN`, `AXIS_RATIO`) are applied to the offset of the two centres in the
viewer frame. "in" and "on" are read from 2D overlap -- the subject box mostly inside the container's
box; or centred over the support with its bottom edge inside the support's top part -- and, for "on"
and the directional relations, from whether the subject's centre lies over the object's footprint.
"""

from __future__ import annotations

import functools

import numpy as np

from narrated.sim.camera import Camera
from narrated.sim.relations import AXIS_RATIO, MARGIN


@functools.lru_cache(maxsize=8)
def _camera(width: int, height: int) -> Camera:
    return Camera(width=width, height=height)


def _table_centre(box, camera: Camera) -> tuple[np.ndarray, float]:
    """Estimated table-plane centre (x, y) and footprint width (m) of the object in a box."""
    x1, _, x2, y2 = box
    left, middle, right = (camera.pixel_to_table((x, y2))[:2] for x in (x1, (x1 + x2) / 2, x2))
    width = float(np.linalg.norm(right - left))
    return middle + camera.forward[:2] * width / 2, width


def table_offset(subject_box, object_box, image_size: tuple[int, int]) -> tuple[float, float, float]:
    """(r, f, object width): the subject's estimated centre minus the object's along the camera's right
    and away from it (m), as `narrated.sim.relations.directional` measures them, and the object's width."""
    camera = _camera(int(image_size[0]), int(image_size[1]))
    subject, _ = _table_centre(subject_box, camera)
    obj, width = _table_centre(object_box, camera)
    offset = subject - obj
    return float(offset @ camera.right[:2]), float(offset @ camera.forward[:2]), width


def _looks_in(s, o) -> bool:
    sx1, sy1, sx2, sy2 = s
    ox1, oy1, ox2, oy2 = o
    inter = max(0.0, min(sx2, ox2) - max(sx1, ox1)) * max(0.0, min(sy2, oy2) - max(sy1, oy1))
    inside = inter / max((sx2 - sx1) * (sy2 - sy1), 1e-9)
    return inside > 0.6 and ox1 <= (sx1 + sx2) / 2 <= ox2 and oy1 + 0.3 * (oy2 - oy1) <= sy2 <= oy2 + 0.5


def _looks_on(s, o) -> bool:
    sx1, sy1, sx2, sy2 = s
    ox1, oy1, ox2, oy2 = o
    return ox1 <= (sx1 + sx2) / 2 <= ox2 and sy1 < oy1 + 0.3 * (oy2 - oy1) and oy1 <= sy2 <= oy1 + 0.8 * (oy2 - oy1)


def rule_holds(relation: str, subject_box, object_box, image_size: tuple[int, int]) -> bool:
    """Whether the rule says `relation` holds between one pair of boxes.

    "in" and "on" look alike in 2D (a subject box over the other's), so each is checked only when asked;
    a directional relation holds only for boxes that look neither in nor on.
    """
    s = tuple(float(v) for v in subject_box)
    o = tuple(float(v) for v in object_box)
    r, f, width = table_offset(s, o, image_size)
    over = abs(r) <= width / 2 and abs(f) <= width / 2
    if relation == "in":
        return _looks_in(s, o)
    if relation == "on":
        # A subject on a support meets it above the table, so its bottom back-projects farther away.
        return _looks_on(s, o) and abs(r) <= width / 2 and -width / 2 <= f <= width
    if _looks_in(s, o) or (_looks_on(s, o) and over):
        return False
    if relation in ("left of", "right of"):
        sign = -1 if relation == "left of" else 1
        return sign * r > MARGIN and abs(r) >= AXIS_RATIO * abs(f)
    if relation in ("behind", "in front of"):
        sign = 1 if relation == "behind" else -1
        return sign * f > MARGIN and abs(f) >= AXIS_RATIO * abs(r)
    raise ValueError(f"unknown relation {relation!r}")


def rule_predictions(examples) -> np.ndarray:
    """Whether the rule says each row's relation holds (bool (N,)) for a `BoxExamples`."""
    return np.array([
        rule_holds(relation, s, o, examples.image_size)
        for relation, s, o in zip(examples.relations, examples.subject_boxes, examples.object_boxes, strict=True)
    ])
