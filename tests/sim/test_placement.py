"""The placement sampler: what it proposes for a relation satisfies that relation by the ground-truth rule."""

import numpy as np
import pytest

from narrated.goals import DIRECTIONAL, RELATIONS
from narrated.sim import Camera, asset, catalogue
from narrated.sim import relations as rules
from narrated.sim.placement import (
    ON_SPREAD,
    allowed_relations,
    beside_xy,
    disc_xy,
    into_xy,
    onto_xy,
    outside_footprint,
    over_top_xy,
    within,
)


def _state(centre, half=0.02) -> rules.BodyState:
    low, high = np.asarray(centre) - half, np.asarray(centre) + half
    return rules.BodyState(tuple(low), tuple(high), (centre[0], centre[1], 0.0))


def test_vocabulary_lives_once():
    assert RELATIONS == ("in", "on", *DIRECTIONAL)
    assert len(set(RELATIONS)) == 6


@pytest.mark.parametrize("relation", DIRECTIONAL)
def test_beside_holds_exactly_its_directional_relation(relation):
    camera = Camera()
    rng = np.random.default_rng(0)
    centre = np.array([0.01, -0.02])
    reference = _state((*centre, 0.02))
    for _ in range(300):
        xy = beside_xy(centre, relation, camera.right, camera.forward, rng, (0.05, 0.14), 0.35)
        offset = np.linalg.norm(xy - centre)
        assert 0.05 - 1e-9 <= offset <= 0.14 * np.hypot(1, 0.35) + 1e-9
        subject = _state((*xy, 0.02))
        assert rules.directional(subject, reference, camera.right, camera.forward) == {relation}


def _drop(scene, subject: str, reference: str, relation: str, rng) -> set[str]:
    scene.clear()
    yaw = float(rng.uniform(-np.pi, np.pi))
    ref = scene.add_object(reference, (0.0, 0.02), yaw=yaw)
    sub = scene.add_object(subject, (0.3, 0.3))
    low, high = scene.aabb(ref)
    size = scene.objects[sub].size
    if relation == "in":
        xy = into_xy(scene.pose(ref)[0][:2], scene.objects[ref].spec, rng)
    elif rng.random() < 0.5:
        xy = onto_xy(low, high, rng)
    else:
        xy = over_top_xy(low, high, rng.uniform(-ON_SPREAD, ON_SPREAD, 2))
    scene.place(sub, (xy[0], xy[1], high[2] + size[2] / 2 + 0.015), yaw=yaw)
    scene.settle()
    return scene.relations(sub, ref)


@pytest.mark.parametrize("container", [a.name for a in catalogue("container")])
def test_into_lands_in_every_container(scene, container):
    rng = np.random.default_rng(1)
    for _ in range(4):
        assert "in" in _drop(scene, "cube", container, "in", rng)


@pytest.mark.parametrize("support", ["book", "board"])
def test_onto_lands_on_every_support(scene, support):
    rng = np.random.default_rng(2)
    for _ in range(6):
        assert "on" in _drop(scene, "cube", support, "on", rng)


def test_allowed_relations_with_and_without_the_fit_check():
    bowl, book, cube = asset("bowl"), asset("book"), asset("cube")
    assert allowed_relations(bowl, subject_size=None) == ("in", *DIRECTIONAL)
    assert allowed_relations(bowl, subject_size=(0.03, 0.03, 0.03)) == ("in", *DIRECTIONAL)
    assert allowed_relations(bowl, subject_size=(0.2, 0.2, 0.03)) == DIRECTIONAL  # does not fit
    assert allowed_relations(book, subject_size=None) == ("on", *DIRECTIONAL)
    assert allowed_relations(cube, subject_size=None) == DIRECTIONAL


def test_disc_and_footprint_filter():
    rng = np.random.default_rng(3)
    points = disc_xy(rng, (0.1, -0.1), 0.05, 200)
    assert all(np.linalg.norm(p - (0.1, -0.1)) <= 0.05 for p in points)
    low, high, half = np.array([0.08, -0.12, 0.0]), np.array([0.12, -0.08, 0.04]), np.array([0.01, 0.01, 0.02])
    kept = outside_footprint(points, half, low, high)
    assert 0 < len(kept) < len(points)
    for placement in kept:
        assert placement[2] == pytest.approx(half[2] + 0.0005)
        inside_x = low[0] - half[0] <= placement[0] <= high[0] + half[0]
        inside_y = low[1] - half[1] <= placement[1] <= high[1] + half[1]
        assert not (inside_x and inside_y)


def test_within():
    area = ((-0.1, 0.1), (-0.2, 0.2))
    assert within((0.0, 0.19), area) and not within((0.11, 0.0), area) and not within((0.0, -0.21), area)
