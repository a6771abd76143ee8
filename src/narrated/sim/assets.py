"""The asset catalogue: graspable objects and open containers, with names, synonyms and a seen/unseen split.

Objects come from `pybullet_data` meshes scaled to tabletop size, or are built from primitives at run
time (`can`, `orange`, `book`). pybullet_data has no bowl, so all containers are generated at run time
as compound collision shapes: a floor plus wall boxes (square walls for box, tray and basket; a ring
of 12 wall segments for the bowl).

Split (documented in the README): the *seen* assets appear in generated training demonstrations and
policy training; the *unseen* assets only in held-out evaluations.

=========  =========  ===================================================  ======
name       kind       size (approx., cm)                                   split
=========  =========  ===================================================  ======
duck       object     4.5 x 4.3 x 3.3 (duck_vhacd, scale 0.5)              seen
cube       object     3.5 cube (cube_small, scale 0.7)                     seen
lego       object     4.1 x 4.1 x 3.1 (lego, scale 1.2)                    seen
ball       object     3.6 diameter (sphere_small, scale 0.6)               seen
mug        object     4.4 x 6.4 x 5.3 (mug, scale 0.5)                     seen
orange     object     4.0 diameter (primitive sphere)                      seen
book       object     10 x 7 x 2 (primitive box; flat top, supports "on")  seen
teddy      object     4.2 x 5.1 x 3.6 (teddy_vhacd, scale 0.5)             unseen
domino     object     0.8 x 3.2 x 6.0 (domino, scale 1.2)                  unseen
can        object     3.2 diameter x 5 (primitive cylinder)                unseen
jenga      object     7.5 x 2.5 x 1.5 (jenga, scale 0.5)                   unseen
board      object     9 x 9 x 2.4 (primitive box; flat top, supports "on") unseen
box        container  5 x 5 inside, 3.5 high                               seen
bowl       container  6 diameter inside, 2.5 high (12-sided ring)          seen
tray       container  11 x 8 inside, 1.5 high                              seen
basket     container  6.5 x 6.5 inside, 5 high                            unseen
=========  =========  ===================================================  ======
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

#: Named colours (RGBA, 0-1) objects and containers can be painted with.
COLORS: dict[str, tuple[float, float, float, float]] = {
    "red": (0.85, 0.12, 0.12, 1.0),
    "green": (0.15, 0.65, 0.2, 1.0),
    "blue": (0.15, 0.3, 0.85, 1.0),
    "yellow": (0.95, 0.85, 0.1, 1.0),
    "orange": (1.0, 0.5, 0.05, 1.0),
    "purple": (0.55, 0.2, 0.7, 1.0),
    "white": (0.92, 0.92, 0.92, 1.0),
    "black": (0.12, 0.12, 0.12, 1.0),
}

WALL_THICKNESS = 0.005


@dataclass(frozen=True)
class AssetSpec:
    """One kind of asset in the catalogue.

    Attributes:
        name: canonical name, as narrated ("duck").
        synonyms: other names a narrator or user may use ("rubber duck").
        kind: "object" (graspable) or "container" (open, static, holds objects).
        split: "seen" (training) or "unseen" (held-out evaluation only).
        urdf: pybullet_data-relative URDF, or None for an asset built from primitives.
        scale: global scaling of the URDF.
        primitive: for built assets, the shape ("sphere", "cylinder", "box", "walls", "ring").
        dims: shape parameters in metres (sphere: radius; cylinder: radius, height; box: half extents;
            walls/ring: inner half x, inner half y (or radius), wall height).
        default_color: colour used when none is asked for.
        flat_top: whether another object can rest on top ("on" is narrated only for these).
        mass: kg (containers are static: mass 0).
    """

    name: str
    synonyms: tuple[str, ...]
    kind: str
    split: str
    urdf: str | None = None
    scale: float = 1.0
    primitive: str | None = None
    dims: tuple[float, ...] = field(default_factory=tuple)
    default_color: str = "white"
    flat_top: bool = False
    mass: float = 0.1

    @property
    def is_container(self) -> bool:
        return self.kind == "container"

    @property
    def names(self) -> tuple[str, ...]:
        """The canonical name followed by its synonyms."""
        return (self.name, *self.synonyms)


_ASSETS: tuple[AssetSpec, ...] = (
    AssetSpec("duck", ("rubber duck", "duckie", "toy duck"), "object", "seen", "duck_vhacd.urdf", 0.5,
              default_color="yellow"),
    AssetSpec("cube", ("block", "toy cube", "square block"), "object", "seen", "cube_small.urdf", 0.7,
              default_color="red"),
    AssetSpec("lego", ("lego brick", "brick", "lego block"), "object", "seen", "lego/lego.urdf", 1.2,
              default_color="blue"),
    AssetSpec("ball", ("sphere", "little ball", "toy ball"), "object", "seen", "sphere_small.urdf", 0.6,
              default_color="green"),
    AssetSpec("mug", ("cup", "coffee mug", "coffee cup"), "object", "seen", "objects/mug.urdf", 0.5,
              default_color="white"),
    AssetSpec("orange", ("tangerine", "fruit"), "object", "seen", primitive="sphere", dims=(0.02,),
              default_color="orange"),
    AssetSpec("book", ("notebook", "textbook"), "object", "seen", primitive="box", dims=(0.05, 0.035, 0.01),
              default_color="purple", flat_top=True, mass=0.3),
    AssetSpec("teddy", ("teddy bear", "bear", "stuffed bear"), "object", "unseen", "teddy_vhacd.urdf", 0.5,
              default_color="orange"),
    AssetSpec("domino", ("domino tile", "tile"), "object", "unseen", "domino/domino.urdf", 1.2,
              default_color="black"),
    AssetSpec("can", ("soda can", "coca cola can", "tin can"), "object", "unseen", primitive="cylinder",
              dims=(0.016, 0.05), default_color="red"),
    AssetSpec("jenga", ("jenga block", "wooden block", "wooden bar"), "object", "unseen", "jenga/jenga.urdf",
              0.5, default_color="yellow"),
    AssetSpec("board", ("cutting board", "chopping board", "wooden board"), "object", "unseen", primitive="box",
              dims=(0.045, 0.045, 0.012), default_color="white", flat_top=True, mass=0.4),
    AssetSpec("box", ("container", "crate", "square box"), "container", "seen", primitive="walls",
              dims=(0.025, 0.025, 0.035), default_color="red", mass=0.0),
    AssetSpec("bowl", ("dish", "round bowl"), "container", "seen", primitive="ring", dims=(0.03, 0.03, 0.025),
              default_color="blue", mass=0.0),
    AssetSpec("tray", ("plate", "flat tray"), "container", "seen", primitive="walls",
              dims=(0.055, 0.04, 0.015), default_color="green", mass=0.0),
    AssetSpec("basket", ("bin", "bucket"), "container", "unseen", primitive="walls",
              dims=(0.0325, 0.0325, 0.05), default_color="purple", mass=0.0),
)


def catalogue(kind: str | None = None, split: str | None = None) -> list[AssetSpec]:
    """The asset catalogue, optionally filtered by kind ("object"/"container") and split ("seen"/"unseen")."""
    for value, allowed in ((kind, ("object", "container")), (split, ("seen", "unseen"))):
        if value is not None and value not in allowed:
            raise ValueError(f"{value!r} is not one of {allowed}")
    return [a for a in _ASSETS if (kind is None or a.kind == kind) and (split is None or a.split == split)]


def asset(name: str) -> AssetSpec:
    """The asset spec named `name` (canonical name or synonym, case-insensitive)."""
    spec = lookup(name)
    if spec is None:
        known = ", ".join(a.name for a in _ASSETS)
        raise KeyError(f"no asset called {name!r} in the catalogue; known assets: {known}")
    return spec


def lookup(phrase: str) -> AssetSpec | None:
    """The asset a noun phrase names ("the small red rubber duck" -> duck), or None.

    Matches the longest catalogue name or synonym that ends the phrase's words (colour and size
    adjectives before it are allowed), falling back to any name contained in the phrase.
    """
    words = phrase.lower().replace("-", " ").split()
    best: tuple[int, AssetSpec] | None = None
    for spec in _ASSETS:
        for name in spec.names:
            name_words = name.split()
            if words[-len(name_words):] == name_words and (best is None or len(name_words) > best[0]):
                best = (len(name_words), spec)
    if best is not None:
        return best[1]
    for spec in _ASSETS:
        for name in spec.names:
            if f" {name} " in f" {' '.join(words)} ":
                return spec
    return None


def color_in(phrase: str) -> str | None:
    """The colour word of a noun phrase ("the red box" -> "red"), or None."""
    for word in phrase.lower().split():
        if word in COLORS:
            return word
    return None


def wall_boxes(spec: AssetSpec) -> list[tuple[tuple[float, float, float], tuple[float, float, float], float]]:
    """The boxes (half extents, centre, yaw) that make a generated container, in its local frame.

    The floor is a thin plate at z in [0, thickness]; the walls stand on the floor's rim.
    """
    inner_x, inner_y, height = spec.dims
    t = WALL_THICKNESS
    boxes = [((inner_x + t, inner_y + t, t / 2), (0.0, 0.0, t / 2), 0.0)]
    if spec.primitive == "walls":
        wall_z = t + height / 2
        boxes += [
            ((inner_x + t, t / 2, height / 2), (0.0, inner_y + t / 2, wall_z), 0.0),
            ((inner_x + t, t / 2, height / 2), (0.0, -inner_y - t / 2, wall_z), 0.0),
            ((t / 2, inner_y, height / 2), (inner_x + t / 2, 0.0, wall_z), 0.0),
            ((t / 2, inner_y, height / 2), (-inner_x - t / 2, 0.0, wall_z), 0.0),
        ]
    elif spec.primitive == "ring":
        segments = 12
        radius = inner_x + t / 2
        half_length = radius * math.tan(math.pi / segments) + t / 2
        for index in range(segments):
            angle = 2 * math.pi * index / segments
            centre = (radius * math.cos(angle), radius * math.sin(angle), t + height / 2)
            boxes.append(((t / 2, half_length, height / 2), centre, angle))
    else:
        raise ValueError(f"{spec.name} is not a generated container")
    return boxes
