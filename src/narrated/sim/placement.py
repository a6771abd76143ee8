"""Where to put a subject so that it stands in a relation to a reference: the one placement sampler.

Every stage that samples relation-satisfying placements draws them here: the scripted teacher
(`narrated.sim.teacher`), the static and benchmark images (`narrated.reward.scenes`), the policy envs'
directional axes (`narrated.policy.envs.tasks`) and the analysis-by-synthesis candidates
(`narrated.policy.synthesis`). A sampled placement is a proposal: the caller puts the subject there,
lets physics settle it and keeps it only if the ground-truth rule of `narrated.sim.relations` holds
(whose `MARGIN` and `AXIS_RATIO` the spreads below stay inside).

By relation, in the viewer frame of `narrated.sim.camera` (`right`, `forward` on the table):

``in``
    Over the container's base, jittered by up to `IN_SPREAD` of its smaller inner half-side (`into_xy`).
``on``
    Over the support's top, within `ON_SPREAD` of its half-extents. The teacher draws the offset
    itself (`onto_xy`); the image set and synthesis draw fractions of the half-extents (`over_top_xy`).
    The two are the same distribution in different float arithmetic, kept apart so that recorded
    datasets stay byte-identical for a seed.
``behind`` / ``in front of`` / ``left of`` / ``right of``
    Along the relation's axis (`relation_axis`) at a drawn distance, sideways by up to a fraction of
    it (`beside_xy`); with a fraction of at most 0.35 the rule's ``AXIS_RATIO`` of 0.5 still holds.

Which relations a placement can show with a reference is `allowed_relations` (with or without the
check that the subject fits in a container).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from narrated.goals import DIRECTIONAL
from narrated.sim.assets import AssetSpec

#: The "in" jitter: at most this fraction of the container's smaller inner half-side.
IN_SPREAD = 0.3
#: The "on" jitter: at most this fraction of the support's half-extents.
ON_SPREAD = 0.3


def relation_axis(relation: str, right: np.ndarray, forward: np.ndarray) -> np.ndarray:
    """The direction a directional relation points along, given the viewer frame's `right` and `forward`."""
    return {"left of": -right, "right of": right, "behind": forward, "in front of": -forward}[relation]


def beside_xy(centre_xy, relation: str, right: np.ndarray, forward: np.ndarray, rng: np.random.Generator,
              distance: tuple[float, float], spread: float) -> np.ndarray:
    """A table point (x, y) in a directional `relation` to `centre_xy`.

    Draws the distance along the relation's axis, uniform in `distance` (min, max), then the sideways
    offset, uniform within `spread` times that distance.
    """
    axis = relation_axis(relation, right, forward)
    across = np.zeros_like(axis)
    across[0], across[1] = -axis[1], axis[0]
    step = rng.uniform(*distance)
    return centre_xy + (step * axis + rng.uniform(-spread, spread) * step * across)[:2]


def into_xy(base_xy, container: AssetSpec, rng: np.random.Generator, spread: float = IN_SPREAD) -> np.ndarray:
    """A table point (x, y) over a container's floor: its base jittered by `spread` of the smaller inner half-side."""
    jitter = spread * min(container.dims[0], container.dims[1])
    return base_xy + rng.uniform(-jitter, jitter, 2)


def onto_xy(low: np.ndarray, high: np.ndarray, rng: np.random.Generator, spread: float = ON_SPREAD) -> np.ndarray:
    """A table point (x, y) over a support's top (AABB `low`, `high`): the offset drawn within `spread` of its
    half-extents (the teacher's draw)."""
    jitter = spread * (high[:2] - low[:2]) / 2
    return ((low + high) / 2)[:2] + rng.uniform(-jitter, jitter)


def over_top_xy(low: np.ndarray, high: np.ndarray, fractions: np.ndarray) -> np.ndarray:
    """Table points (x, y) over a support's top (AABB `low`, `high`) at `fractions` (..., 2) of its
    half-extents from its middle (the fractions drawn by the caller)."""
    return (low[:2] + high[:2]) / 2 + fractions * (high[:2] - low[:2]) / 2


def disc_xy(rng: np.random.Generator, centre, radius: float, count: int) -> list[np.ndarray]:
    """`count` table points (x, y) uniform in the disc of `radius` around `centre`."""
    angle = rng.uniform(0, 2 * math.pi, count)
    distance = radius * np.sqrt(rng.uniform(0, 1, count))
    cx, cy = centre
    return [np.array([cx + d * math.cos(a), cy + d * math.sin(a)]) for a, d in zip(angle, distance, strict=True)]


def footprint_corners(half: np.ndarray) -> np.ndarray:
    """The 4 corners (4, 2) of a footprint of half-extents `half`, relative to its centre."""
    return np.array([[sx * half[0], sy * half[1]] for sx in (-1, 1) for sy in (-1, 1)])


def outside_footprint(centres, half: np.ndarray, low: np.ndarray, high: np.ndarray) -> list[np.ndarray]:
    """The subject placements (x, y, z), resting on the table, of those `centres` whose footprint (half-extents
    `half`, the subject upright at yaw 0) lies wholly outside the AABB footprint `low`, `high`."""
    corners = footprint_corners(half)
    kept = []
    for centre in centres:
        points = centre + corners
        overlap_x = points[:, 0].min() <= high[0] and points[:, 0].max() >= low[0]
        overlap_y = points[:, 1].min() <= high[1] and points[:, 1].max() >= low[1]
        if not (overlap_x and overlap_y):
            kept.append(np.array([*centre, half[2] + 0.0005]))
    return kept


def within(xy, area: tuple[tuple[float, float], tuple[float, float]]) -> bool:
    """Whether a table point lies in `area` ((x low, x high), (y low, y high))."""
    (x_low, x_high), (y_low, y_high) = area
    return bool(x_low <= xy[0] <= x_high and y_low <= xy[1] <= y_high)


def fits_inside(subject_size, container: AssetSpec, slack: float = 0.004) -> bool:
    """Whether an object of local extents `subject_size` fits in a container when aligned with it."""
    inner_x, inner_y, _ = container.dims
    if container.primitive == "ring":
        return float(np.hypot(subject_size[0], subject_size[1])) / 2 <= inner_x - slack / 2
    return subject_size[0] <= 2 * inner_x - slack and subject_size[1] <= 2 * inner_y - slack


def allowed_relations(reference: AssetSpec, *, subject_size: Sequence[float] | None) -> tuple[str, ...]:
    """The relations a placement can show with `reference`: "in" for a container, "on" for a flat top, and the
    directional ones.

    `subject_size` is the fit check: with a subject's local extents, "in" is left out when the subject
    does not fit in the container (`fits_inside`); with None every container allows "in".
    """
    if reference.is_container:
        if subject_size is not None and not fits_inside(subject_size, reference):
            return DIRECTIONAL
        return ("in", *DIRECTIONAL)
    if reference.flat_top:
        return ("on", *DIRECTIONAL)
    return DIRECTIONAL
