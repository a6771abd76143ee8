"""What physics lets the robot do with the catalogue (`narrated.sim.affordances`): the stored table against
fresh simulation, the hold and rule verdicts, and the task family built from it."""

from __future__ import annotations

import pytest

from narrated.goals import DIRECTIONAL, RELATIONS
from narrated.policy.envs.tasks import RELATION_PAIRS, SPLITS, refusal, relation_pairs, roles
from narrated.sim import affordances
from narrated.sim.assets import asset, catalogue


@pytest.fixture(scope="module")
def probe():
    probe = affordances.DropProbe()
    yield probe
    probe.close()


def test_containers_are_fixed_and_objects_that_fit_the_open_gripper_are_held():
    opening = affordances.gripper_opening()
    assert 0 < opening < 0.5
    for spec in catalogue():
        verdict = affordances.hold_verdict(spec, opening)
        if spec.is_container:
            assert not verdict.allowed and "fixed to the table" in verdict.reason
        else:
            assert verdict.allowed == (min(affordances.footprint(spec)) <= opening - affordances.GRIP_SLACK)
    narrow = affordances.hold_verdict(asset("book"), opening=min(affordances.footprint(asset("book"))))
    assert not narrow.allowed and "does not fit in the open gripper" in narrow.reason


@pytest.mark.parametrize(("subject", "relation", "reference", "words"), [
    ("duck", "in", "cube", "not a container"),
    ("cube", "on", "box", "is a container"),
    ("cube", "left of", "cube", "both the cube"),
])
def test_the_rule_refuses_without_simulating(subject, relation, reference, words):
    verdict = affordances.rule_verdict(asset(subject), relation, asset(reference))
    assert not verdict.possible and not verdict.allowed and words in verdict.reason


def test_directional_relations_take_any_two_assets():
    for relation in DIRECTIONAL:
        assert affordances.rule_verdict(asset("book"), relation, asset("tray")).allowed


def test_drops_are_deterministic_and_the_stored_table_matches_them(probe):
    for subject, relation, reference in [("duck", "in", "box"), ("book", "in", "box"), ("ball", "on", "orange")]:
        fresh = probe.verdict(asset(subject), relation, asset(reference))
        assert fresh == probe.verdict(asset(subject), relation, asset(reference))
        assert fresh == affordances.verdict(subject, relation, reference)


def test_what_fits_goes_in_and_what_does_not_is_refused(probe):
    assert probe.verdict(asset("cube"), "in", asset("box")).allowed
    book = probe.verdict(asset("book"), "in", asset("box"))
    assert not book.allowed and "does not fit in the box" in book.reason
    # the rule alone reads the book lying across the box's walls as in it; the probe wants it below the rim
    assert not probe.drop("book", "in", "box", 0.0, (0.0, 0.0))


def test_a_flat_top_keeps_a_subject_and_a_round_one_does_not(probe):
    assert probe.verdict(asset("cube"), "on", asset("book")).allowed
    ball = probe.verdict(asset("cube"), "on", asset("ball"))
    assert not ball.allowed and "does not stay on the ball" in ball.reason


@pytest.mark.slow
def test_the_stored_table_is_what_the_code_computes():
    assert affordances.compute_table() == affordances.table()


def test_the_family_is_every_allowed_triple_of_a_split():
    for relation in RELATIONS:
        for split in SPLITS:
            pairs = RELATION_PAIRS[relation][split]
            assert pairs == relation_pairs(relation, split)
            names = {spec.name for spec in catalogue(split=split)}
            for subject, reference in pairs:
                assert {subject, reference} <= names and refusal(subject, relation, reference) is None
    seen = {s for r in RELATIONS for s, _ in RELATION_PAIRS[r]["seen"]}
    unseen = {s for r in RELATIONS for s, _ in RELATION_PAIRS[r]["unseen"]}
    assert not seen & unseen


def test_every_holdable_object_is_a_subject_and_refusals_say_why_and_what_instead():
    holdable = {spec.name for spec in catalogue() if affordances.holdable(spec.name).allowed}
    assert holdable == {spec.name for spec in catalogue(kind="object")}
    for relation in RELATIONS:
        assert set(roles(relation)[1]) == holdable
    message = refusal("book", "in", "box")
    assert message.startswith("the book does not fit in the box") and "the book can go inside: tray" in message
    assert "what the robot can put on top of the book" in refusal("box", "on", "book")
