import numpy as np
import pytest

from narrated.sim.relations import MARGIN


def _pair(scene, subject_xy, reference="cube", subject="lego", reference_xy=(0.0, 0.0), z=None):
    ref = scene.add_object(reference, reference_xy)
    position = subject_xy if z is None else (*subject_xy, z)
    sub = scene.add_object(subject, position)
    scene.settle()
    return sub, ref


# The camera looks from +x toward -x: its right is +y, "behind" is -x.
@pytest.mark.parametrize(
    ("offset", "expected"),
    [
        ((0.0, -0.1), {"left of"}),
        ((0.0, 0.1), {"right of"}),
        ((-0.1, 0.0), {"behind"}),
        ((0.1, 0.0), {"in front of"}),
        ((-0.1, -0.1), {"behind", "left of"}),
    ],
)
def test_directional_relations(scene, offset, expected):
    sub, ref = _pair(scene, offset)
    assert scene.relations(sub, ref) == expected


def test_directional_needs_a_margin(scene):
    sub, ref = _pair(scene, (0.0, -(MARGIN - 0.01)), reference="ball", subject="ball")
    assert scene.relations(sub, ref) == set()


def test_mirror_relations(scene):
    sub, ref = _pair(scene, (0.0, -0.1))
    assert scene.relations(ref, sub) == {"right of"}


def test_in_container_positive_and_negative(scene):
    box = scene.add_object("box", (0.0, 0.0), yaw=0.4)
    inside = scene.add_object("cube", (0.0, 0.0, 0.06), yaw=0.4)
    outside = scene.add_object("ball", (0.0, 0.12))
    scene.settle()
    assert scene.relations(inside, box) == {"in"}
    assert "in" not in scene.relations(outside, box)
    assert scene.relations(outside, box) == {"right of"}


def test_in_the_round_bowl(scene):
    bowl = scene.add_object("bowl", (0.05, 0.05))
    ball = scene.add_object("ball", (0.05, 0.05, 0.05))
    scene.settle()
    assert scene.relations(ball, bowl) == {"in"}


def test_in_needs_a_container_and_on_needs_a_support(scene):
    book = scene.add_object("book", (0.0, 0.0))
    cube = scene.add_object("cube", (0.0, 0.0, 0.05))
    scene.settle()
    assert scene.relations(cube, book) == {"on"}
    far = scene.add_object("lego", (-0.12, 0.0))
    scene.settle()
    assert "on" not in scene.relations(far, book)


def test_held_above_a_container_is_not_in(scene):
    box = scene.add_object("box", (0.0, 0.0))
    cube = scene.add_object("cube", (0.0, 0.0, 0.2))
    # no settle: the cube hangs 20 cm above the box
    assert "in" not in scene.relations(cube, box)
    assert np.isclose(scene.centre(cube)[2], 0.2)
