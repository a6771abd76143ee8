"""The shipped detector on a few fixed rendered layouts: "in" is rejected for subjects standing well
away from a container (straight behind it above all) and accepted for subjects inside one; and the
validation probes' layouts are what they say they are."""

from __future__ import annotations

import numpy as np
import pytest

from narrated.reward.detector import RewardDetector

#: (subject, container, offset along the camera's forward, offset along its right) in metres.
FAR = [
    ("duck", "bowl", 0.12, 0.0), ("mug", "bowl", 0.11, 0.0), ("lego", "box", 0.13, 0.0),
    ("cube", "tray", 0.12, 0.0), ("teddy", "basket", 0.12, 0.0), ("domino", "basket", 0.10, 0.0),
    ("ball", "box", 0.0, 0.10), ("orange", "bowl", 0.0, -0.10), ("duck", "tray", -0.11, 0.0),
    ("jenga", "basket", 0.06, 0.08),
]
INSIDE = [("duck", "bowl"), ("cube", "box"), ("lego", "tray"), ("mug", "box"), ("teddy", "basket")]


@pytest.fixture(scope="module")
def scene():
    from narrated.sim.scene import TabletopScene

    with TabletopScene(with_robot=False) as tabletop:
        yield tabletop


@pytest.fixture(scope="module")
def shipped():
    return RewardDetector.load()


def _render(scene, subject: str, container: str, forward: float, right: float, inside: bool = False):
    scene.clear()
    reference = scene.add_object(container, (0.03, 0.0), yaw=0.3)
    centre = scene.centre(reference)
    if inside:
        top = scene.aabb(reference)[1][2]
        position = (centre[0], centre[1], top + 0.04)
    else:
        offset = forward * scene.camera.forward + right * scene.camera.right
        position = (centre[0] + offset[0], centre[1] + offset[1])
    moved = scene.add_object(subject, position, yaw=0.5)
    scene.settle()
    return scene.render(), scene.relations(moved, reference)


@pytest.mark.parametrize(("subject", "container", "forward", "right"), FAR)
def test_far_subjects_are_not_in(scene, shipped, subject, container, forward, right):
    view, truth = _render(scene, subject, container, forward, right)
    assert "in" not in truth
    assert not shipped.reward(view, f"the {subject} is in the {container}")


@pytest.mark.parametrize(("subject", "container"), INSIDE)
def test_subjects_inside_are_in(scene, shipped, subject, container):
    view, truth = _render(scene, subject, container, 0.0, 0.0, inside=True)
    assert truth == {"in"}
    assert shipped.reward(view, f"the {subject} is in the {container}")


def test_probes_hold_what_they_claim():
    from narrated.reward.probes import far_probe, large_in_small_probe

    far, angles, radii = far_probe(per_pair=1, seed=5, split="unseen", distance=(0.10, 0.14), angles=(-0.3, 0.3))
    assert len(far) >= 3 and (far.labels == 0).all() and not any("in" in t.split("|") for t in far.true_relations)
    assert ((radii >= 0.10) & (radii <= 0.14)).all() and (np.abs(angles) <= 0.3).all()
    assert all(t in ("behind", "behind|left of", "behind|right of") for t in far.true_relations)
    large = large_in_small_probe(per_pair=1, seed=5, split="seen")
    assert len(large) >= 1 and (large.labels == 1).all() and set(large.true_relations) == {"in"}
    assert {p.split("/")[0] for p in large.pairs} <= {"mug"}
