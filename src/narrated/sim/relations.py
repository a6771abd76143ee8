"""Ground-truth spatial relations: a hard-coded geometric function of 3D poses, relative to the camera.

The rules, exactly (lengths in metres; "centre" is the centre of a body's world AABB; the viewer
frame has `right` = the camera's right projected on the table and `forward` = the horizontal
direction away from the camera, see `narrated.sim.camera`):

``in`` (the object must be a container)
    The subject's centre, in the container's frame (origin at the middle of its floor's underside,
    rotated by its yaw), lies inside the inner footprint (``|x| <= inner_half_x``, ``|y| <= inner_half_y``;
    for the round bowl ``x^2 + y^2 <= r^2``), and the subject's lowest point lies between 1 cm below the
    container's base and its rim (base + floor thickness + wall height).
``on`` (the object must not be a container)
    The subject's centre lies over the object's AABB footprint (x and y), and the subject's lowest
    point lies within `ON_TOLERANCE` of the object's highest point, and above the table by 5 mm.
``left of`` / ``right of`` / ``behind`` / ``in front of``
    Only when the subject is neither in nor on the object. With ``d`` = subject centre - object
    centre on the table plane, ``r = d . right`` and ``f = d . forward``: ``left of`` iff
    ``r < -MARGIN`` and ``|r| >= AXIS_RATIO * |f|``; ``right of`` iff ``r > MARGIN`` and
    ``|r| >= AXIS_RATIO * |f|``; ``behind`` (farther from the camera) iff ``f > MARGIN`` and
    ``|f| >= AXIS_RATIO * |r|``; ``in front of`` iff ``f < -MARGIN`` and ``|f| >= AXIS_RATIO * |r|``.
    A diagonal placement can hold two of them (``{"left of", "behind"}``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

MARGIN = 0.04
AXIS_RATIO = 0.5
ON_TOLERANCE = 0.02
IN_BELOW_BASE = 0.01


@dataclass(frozen=True)
class BodyState:
    """What the relation rule needs to know of one body.

    Attributes:
        aabb_min: world AABB lower corner.
        aabb_max: world AABB upper corner.
        base_position: world position of the body's base frame (for containers: middle of the floor's underside).
        yaw: rotation about +z (rad).
        container: for containers, (inner_half_x, inner_half_y, rim height above base, round); else None.
    """

    aabb_min: tuple[float, float, float]
    aabb_max: tuple[float, float, float]
    base_position: tuple[float, float, float]
    yaw: float = 0.0
    container: tuple[float, float, float, bool] | None = None

    @property
    def centre(self) -> np.ndarray:
        return (np.asarray(self.aabb_min) + np.asarray(self.aabb_max)) / 2


def is_in(subject: BodyState, container: BodyState) -> bool:
    """The ``in`` rule (see the module docstring)."""
    if container.container is None:
        return False
    inner_x, inner_y, rim, round_ = container.container
    offset = subject.centre - np.asarray(container.base_position)
    cos, sin = math.cos(-container.yaw), math.sin(-container.yaw)
    local_x = cos * offset[0] - sin * offset[1]
    local_y = sin * offset[0] + cos * offset[1]
    if round_:
        inside = local_x**2 + local_y**2 <= inner_x**2
    else:
        inside = abs(local_x) <= inner_x and abs(local_y) <= inner_y
    base_z = container.base_position[2]
    return bool(inside and base_z - IN_BELOW_BASE <= subject.aabb_min[2] <= base_z + rim)


def is_on(subject: BodyState, support: BodyState) -> bool:
    """The ``on`` rule (see the module docstring)."""
    if support.container is not None:
        return False
    centre = subject.centre
    over = (
        support.aabb_min[0] <= centre[0] <= support.aabb_max[0]
        and support.aabb_min[1] <= centre[1] <= support.aabb_max[1]
    )
    touching = abs(subject.aabb_min[2] - support.aabb_max[2]) <= ON_TOLERANCE
    return bool(over and touching and subject.aabb_min[2] > 0.005)


def directional(subject: BodyState, reference: BodyState, right: np.ndarray, forward: np.ndarray) -> set[str]:
    """The viewer-relative relations ``left of``, ``right of``, ``behind``, ``in front of``."""
    offset = subject.centre - reference.centre
    r = float(offset @ right)
    f = float(offset @ forward)
    found = set()
    if abs(r) >= AXIS_RATIO * abs(f):
        if r < -MARGIN:
            found.add("left of")
        elif r > MARGIN:
            found.add("right of")
    if abs(f) >= AXIS_RATIO * abs(r):
        if f > MARGIN:
            found.add("behind")
        elif f < -MARGIN:
            found.add("in front of")
    return found


def relations(subject: BodyState, reference: BodyState, right: np.ndarray, forward: np.ndarray) -> set[str]:
    """All relations that hold between `subject` and `reference`, e.g. ``{"in"}`` or ``{"left of", "behind"}``."""
    if is_in(subject, reference):
        return {"in"}
    if is_on(subject, reference):
        return {"on"}
    return directional(subject, reference, right, forward)
