"""A hand-written geometric rule on the same 2D boxes the relation module sees (the benchmark's ceiling).

It knows what the learned module must discover: the camera looks across the table from its near side,
so "behind" is higher in the image (the box's bottom edge, where the object meets the table, is
nearer the top), "left of" is smaller x, and depth is foreshortened by about the sine of the camera's
elevation (~0.69). "in" and "on" are read from overlap: the subject box mostly inside the container's
box; or centred over the support with its bottom edge inside the support's top part.
"""

from __future__ import annotations

import numpy as np

#: Image-vertical to image-horizontal scale of table distances (1 / sin(elevation of the camera)).
DEPTH_SCALE = 1.45
#: Minimum offset, as a fraction of the image width, for a directional relation.
MARGIN = 0.06
AXIS_RATIO = 0.5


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
    if relation == "in":
        return _looks_in(s, o)
    if relation == "on":
        return _looks_on(s, o)
    if _looks_in(s, o) or _looks_on(s, o):
        return False
    width = float(image_size[0])
    dx = ((s[0] + s[2]) - (o[0] + o[2])) / 2 / width
    df = (o[3] - s[3]) / width * DEPTH_SCALE  # > 0: the subject meets the table farther away
    if relation in ("left of", "right of"):
        sign = -1 if relation == "left of" else 1
        return sign * dx > MARGIN and abs(dx) >= AXIS_RATIO * abs(df)
    if relation in ("behind", "in front of"):
        sign = 1 if relation == "behind" else -1
        return sign * df > MARGIN and abs(df) >= AXIS_RATIO * abs(dx)
    raise ValueError(f"unknown relation {relation!r}")


def rule_predictions(examples) -> np.ndarray:
    """Whether the rule says each row's relation holds (bool (N,)) for a `BoxExamples`."""
    return np.array([
        rule_holds(relation, s, o, examples.image_size)
        for relation, s, o in zip(examples.relations, examples.subject_boxes, examples.object_boxes, strict=True)
    ])
