"""The utterance parser: goals, spans, errors, backends, and one fixture utterance per style and relation.

Accuracy over the whole fixture (and its targets) is `benchmarks/parser_accuracy.py`'s, not a unit test's.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from narrated.goals import RELATIONS, Goal
from narrated.language import ParsedGoal, ParseError, UnsupportedRelationError, parse, parse_goal, tokenize
from narrated.language.relations import SUPPORTED_PHRASES, UNSUPPORTED_PHRASES
from narrated.language.spacy_backend import spacy_available

FIXTURE = Path(__file__).parent / "data" / "parser_fixture.jsonl"
needs_spacy = pytest.mark.skipif(not spacy_available(), reason="spaCy or an English pipeline is not installed")


def fixture_entries() -> list[dict]:
    return [json.loads(line) for line in FIXTURE.read_text(encoding="utf-8").splitlines() if line.strip()]


def one_per_style_and_relation() -> list[dict]:
    """The first goal utterance of the fixture for each (style, relation): 18 sentences."""
    chosen: dict[tuple, dict] = {}
    for entry in fixture_entries():
        if "error" not in entry:
            chosen.setdefault((entry["style"], entry["relation"]), entry)
    return list(chosen.values())


def test_issue_example_with_spans():
    parsed = parse("I am placing the coca cola can on top of the book")
    assert isinstance(parsed, ParsedGoal)
    assert parsed.goal == Goal("coca cola can", "on", "book")
    assert parsed.tokens == tuple(tokenize("I am placing the coca cola can on top of the book"))
    assert parsed.phrase(parsed.subject_span) == "coca cola can"
    assert parsed.phrase(parsed.relation_span) == "on top of"
    assert parsed.phrase(parsed.object_span) == "book"
    assert parsed.subject_span[1] <= parsed.relation_span[0] < parsed.relation_span[1] <= parsed.object_span[0]


@pytest.mark.parametrize(
    ("sentence", "goal"),
    [
        ("I am placing the duck inside the red box", ("duck", "in", "red box")),
        ("now the cube goes to the left of the mug", ("cube", "left of", "mug")),
        ("okay, now I put the yellow duck behind the blue bowl", ("yellow duck", "behind", "blue bowl")),
        ("the ball is now in front of the tray", ("ball", "in front of", "tray")),
        ("put the orange inside the bowl", ("orange", "in", "bowl")),
        ("the cup is to the left of the bottle", ("cup", "left of", "bottle")),
        ("the orange should be in the bowl", ("orange", "in", "bowl")),
        ("the bowl now holds the orange", ("orange", "in", "bowl")),
        ("the book has the can on it", ("can", "on", "book")),
        ("into the bowl goes the orange", ("orange", "in", "bowl")),
        ("um, I'm dropping the, uh, small red cube onto the plate", ("small red cube", "on", "plate")),
        ("the cup can go in back of the box", ("cup", "behind", "box")),
        ("the coca cola can can go on the right-hand side of the box", ("coca cola can", "right of", "box")),
        ("let's move the rubber duckie within the basket", ("rubber duckie", "in", "basket")),
    ],
)
def test_rule_backend_forms(sentence, goal):
    assert parse_goal(sentence) == Goal(*goal)


def test_containment_span_is_the_verb():
    parsed = parse("the bowl now holds the orange")
    assert parsed.phrase(parsed.relation_span) == "holds"
    assert parsed.phrase(parsed.subject_span) == "orange"
    assert parsed.phrase(parsed.object_span) == "bowl"


def test_every_synonym_maps_to_its_relation():
    for phrase, relation in SUPPORTED_PHRASES.items():
        if phrase.endswith(" of") or phrase in {"on top", "held by", "contained by"}:
            sentence = f"I put the red cube {phrase} the blue bowl"
        else:
            sentence = f"the red cube goes {phrase} the blue bowl"
        if phrase == "on top":
            continue  # "on top" takes no object
        assert parse_goal(sentence) == Goal("red cube", relation, "blue bowl"), phrase


@pytest.mark.parametrize("phrase", sorted(UNSUPPORTED_PHRASES))
def test_unsupported_relations_name_themselves(phrase):
    with pytest.raises(UnsupportedRelationError) as error:
        parse(f"I put the red cube {phrase} the blue bowl")
    assert error.value.relation == UNSUPPORTED_PHRASES[phrase]
    message = str(error.value)
    assert repr(UNSUPPORTED_PHRASES[phrase]) in message
    assert all(relation in message for relation in RELATIONS)
    assert isinstance(error.value, ParseError)


@pytest.mark.parametrize(
    "sentence",
    ["", "hello there", "put it in the box", "the ball goes to the right", "in the box", "I'm picking up the mug"],
)
def test_unparseable_raises_parse_error_with_sentence(sentence):
    with pytest.raises(ParseError) as error:
        parse(sentence)
    assert not isinstance(error.value, UnsupportedRelationError)
    assert repr(sentence) in str(error.value)
    assert error.value.reason


def test_unknown_backend():
    with pytest.raises(ValueError, match="rule, spacy, auto"):
        parse("the cube is in the box", backend="stanford")


@pytest.mark.parametrize("entry", one_per_style_and_relation(), ids=lambda e: f"{e['style']}-{e['relation']}")
def test_rule_backend_on_each_style_and_relation_of_the_fixture(entry):
    assert parse_goal(entry["sentence"]) == Goal(entry["subject"], entry["relation"], entry["object"])


def test_fixture_shape():
    entries = fixture_entries()
    goals = [e for e in entries if "error" not in e]
    assert len(goals) >= 200
    assert sum(e["style"] == "free" for e in goals) >= 50
    for entry in goals:
        Goal(entry["subject"], entry["relation"], entry["object"])  # valid goals only


def test_fixture_errors_are_raised():
    for entry in fixture_entries():
        if entry.get("error") == "unsupported":
            with pytest.raises(UnsupportedRelationError) as error:
                parse(entry["sentence"])
            assert error.value.relation == entry["relation"]
        elif entry.get("error") == "parse":
            with pytest.raises(ParseError):
                parse(entry["sentence"])


@needs_spacy
def test_spacy_backend_parses_issue_example():
    parsed = parse("I am placing the coca cola can on top of the book", backend="spacy")
    assert parsed.backend == "spacy"
    assert parsed.goal == Goal("coca cola can", "on", "book")
    assert parsed.phrase(parsed.subject_span) == "coca cola can"
    assert parsed.phrase(parsed.relation_span) == "on top of"


@needs_spacy
def test_spacy_backend_containment_and_unsupported():
    assert parse_goal("the blue bowl holds the little ball", backend="spacy") == Goal("little ball", "in", "blue bowl")
    with pytest.raises(UnsupportedRelationError):
        parse("the duck is next to the bowl", backend="spacy")


@needs_spacy
def test_auto_falls_back_to_spacy_only_when_the_rules_fail(monkeypatch):
    from narrated.language import parser

    sentence = "the blue bowl holds the little ball"
    assert parse(sentence, backend="auto").backend == "rule"

    def fail(text):
        raise ParseError(text, "pretend the rules cannot read it")

    monkeypatch.setattr(parser, "_parse_rule", fail)
    parsed = parse(sentence, backend="auto")
    assert parsed.backend == "spacy"
    assert parsed.goal == Goal("little ball", "in", "blue bowl")


def test_auto_keeps_unsupported_relation_errors():
    with pytest.raises(UnsupportedRelationError):
        parse("the duck is next to the bowl", backend="auto")
