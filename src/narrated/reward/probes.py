"""Probe layouts for the reward detector's "in" decision, beside the benchmark's mixed images.

* `far_probe`: a subject standing 8-20 cm (centre to centre, on the table) from a container, in any
  direction of the viewer frame -- never "in" by the simulator's rule. Each row's sentence says it is
  ("the duck is in the box"), so every acceptance is a false positive. The angle of each row (0 =
  straight behind, away from the camera; pi/2 = right of) is returned beside the rows.
* `large_in_small_probe`: the largest subjects of a split put inside the smaller containers (the rule
  says "in"): every rejection is a missed positive.

Images are drawn from ``default_rng(PROBE_SEED_BASE + seed)``: neither training data (seeds below
1,000,000), the benchmark (2,000,000 on) nor its validation seeds use them.
"""

from __future__ import annotations

import numpy as np

from narrated.config.choices import Split
from narrated.reward.scenes import PLACEMENT_AREA, BoxExamples, PairRenderer, subjects_for
from narrated.seeds import LARGE_IN_SMALL_OFFSET, PROBE_SEED_BASE
from narrated.sim.assets import COLORS, AssetSpec, catalogue
from narrated.sim.narration import narrate

#: Subjects whose largest table-plane extent (m) is at least this count as large (mug, teddy, can, ...).
LARGE_SUBJECT = 0.05
#: Containers whose inner footprint's smaller half-side (m) is at most this count as small.
SMALL_CONTAINER = 0.033


def _colors(rng: np.random.Generator) -> tuple[str, str]:
    colors = list(COLORS)
    return colors[int(rng.integers(len(colors)))], colors[int(rng.integers(len(colors)))]


def _place_at_offset(renderer: PairRenderer, subject: AssetSpec, reference: AssetSpec, radius: float,
                     angle: float, rng: np.random.Generator, colors: tuple[str, str], attempts: int = 12):
    """Reference anywhere it fits; subject at `radius` from its centre at `angle` in the viewer frame."""
    scene = renderer.scene
    right, forward = scene.camera.right[:2], scene.camera.forward[:2]
    offset = radius * (np.cos(angle) * forward + np.sin(angle) * right)
    (x_low, x_high), (y_low, y_high) = PLACEMENT_AREA
    for _ in range(attempts):
        ref_xy = np.array([rng.uniform(x_low, x_high), rng.uniform(y_low, y_high)])
        target = ref_xy + offset
        if not (x_low <= target[0] <= x_high and y_low <= target[1] <= y_high):
            continue
        scene.clear()
        ref = scene.add_object(reference.name, tuple(ref_xy), yaw=float(rng.uniform(-np.pi, np.pi)), color=colors[1])
        centre = scene.centre(ref)[:2]
        sub = scene.add_object(subject.name, tuple(centre + offset), yaw=float(rng.uniform(-np.pi, np.pi)),
                               color=colors[0])
        scene.settle()
        moved = np.linalg.norm(scene.centre(sub)[:2] - scene.centre(ref)[:2])
        truth = scene.relations(sub, ref)
        view = scene.render()
        if "in" in truth or moved < 0.075 or sub not in view.boxes or ref not in view.boxes:
            continue
        return view.boxes[sub], view.boxes[ref], truth
    return None


def far_probe(per_pair: int = 6, seed: int = 0, split: Split = "seen", distance: tuple[float, float] = (0.08, 0.20),
              angles: tuple[float, float] = (-np.pi, np.pi), image_size: tuple[int, int] = (128, 128)):
    """"in" sentences of subjects 8-20 cm from a container: (BoxExamples, angles (N,), radii (N,)).

    Args:
        per_pair: images per (subject, container) pair of the split.
        seed: probe seed.
        split: "seen" or "unseen" assets.
        distance: (min, max) centre distance (m).
        angles: (min, max) direction, radians from "straight behind" towards "right of".
        image_size: (width, height).
    """
    rng = np.random.default_rng(PROBE_SEED_BASE + seed)
    renderer = PairRenderer(image_size)
    rows, kept_angles, kept_radii = [], [], []
    try:
        for container in catalogue("container", split):
            for subject in subjects_for(split):
                for _ in range(per_pair):
                    radius, angle = float(rng.uniform(*distance)), float(rng.uniform(*angles))
                    colors = _colors(rng)
                    rendered = _place_at_offset(renderer, subject, container, radius, angle, rng, colors)
                    if rendered is None:
                        continue
                    sentence = narrate("in", (subject, colors[0]), (container, colors[1]), rng)
                    rows.append((sentence, rendered[0], rendered[1], "in", 0.0, "|".join(sorted(rendered[2])),
                                 f"{subject.name}/{container.name}"))
                    kept_angles.append(angle)
                    kept_radii.append(radius)
    finally:
        renderer.close()
    return BoxExamples.from_rows(rows, image_size), np.array(kept_angles), np.array(kept_radii)


def subject_extent(spec: AssetSpec) -> float:
    """Largest table-plane extent (m) of an asset, measured in a scene."""
    from narrated.sim.scene import TabletopScene

    with TabletopScene(with_robot=False) as scene:
        size = scene.objects[scene.add_object(spec.name, (0.0, 0.0))].size
    return float(max(size[0], size[1]))


def large_in_small_probe(per_pair: int = 8, seed: int = 0, split: Split = "seen",
                         image_size: tuple[int, int] = (128, 128)) -> BoxExamples:
    """"in" positives of the split's large subjects (`LARGE_SUBJECT`) in its small containers
    (`SMALL_CONTAINER`; the split's smallest when none is), checked by the rule."""
    rng = np.random.default_rng(PROBE_SEED_BASE + LARGE_IN_SMALL_OFFSET + seed)
    containers = catalogue("container", split)
    small = [c for c in containers if min(c.dims[:2]) <= SMALL_CONTAINER] or [min(containers, key=lambda c: c.dims[0])]
    large = [s for s in subjects_for(split) if subject_extent(s) >= LARGE_SUBJECT]
    renderer = PairRenderer(image_size)
    rows = []
    try:
        for container in small:
            for subject in large:
                for _ in range(per_pair):
                    colors = _colors(rng)
                    rendered = renderer.render_pair(subject, container, "in", rng, colors)
                    if rendered is None:
                        continue
                    sentence = narrate("in", (subject, colors[0]), (container, colors[1]), rng)
                    rows.append((sentence, rendered[0], rendered[1], "in", 1.0, "|".join(sorted(rendered[2])),
                                 f"{subject.name}/{container.name}"))
    finally:
        renderer.close()
    return BoxExamples.from_rows(rows, image_size)
