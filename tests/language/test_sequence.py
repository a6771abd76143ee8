"""Goal sequences from one instruction (`narrated.language.sequence`)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from narrated.goals import Goal
from narrated.language import ParseError, parse_goal
from narrated.language.sequence import ClauseError, UnsupportedInstructionError, goal_sequence, parse_sequence

DEV = Path(__file__).parent / "data" / "sequences" / "dev.jsonl"


def triples(sentence: str) -> list[tuple[str, str, str]]:
    return [(g.subject, g.relation, g.object) for g in goal_sequence(sentence)]


def test_one_goal_is_what_the_single_goal_parser_reads():
    sentence = "put the lego inside the blue bowl"
    assert goal_sequence(sentence) == [parse_goal(sentence)]
    (step,) = parse_sequence(sentence)
    assert step.clause == sentence and step.parse.goal == step.goal


def test_then_and_ellipsis_keep_the_order_said():
    assert triples("put the duck in the red box, then put the orange to the left of the blue bowl and the can on "
                   "the book") == [("duck", "in", "red box"), ("orange", "left of", "blue bowl"),
                                   ("can", "on", "book")]


def test_a_pronoun_moves_the_object_the_clause_before_moved():
    assert triples("put the ball in the box and then put it behind the bowl") == [
        ("ball", "in", "box"), ("ball", "behind", "bowl")]


@pytest.mark.parametrize("sentence", [
    "put the ball in the box after you put the cube on the book",
    "put the ball in the box, but before that put the cube on the book",
    "put the ball in the box after putting the cube on the book",
    "after putting the cube on the book, put the ball in the box",
    "first put the cube on the book. next, put the ball in the box",
])
def test_ordering_words(sentence):
    assert triples(sentence) == [("cube", "on", "book"), ("ball", "in", "box")]


def test_next_to_is_no_ordering_word():
    with pytest.raises(ParseError, match="next to"):
        goal_sequence("put the ball next to the box")


@pytest.mark.parametrize("sentence", ["do not put the duck in the red box", "don't put the ball in the box",
                                      "never put the mug behind the book",
                                      "put the duck in the box, then don't put the ball in the bowl"])
def test_negated_instructions_are_refused(sentence):
    with pytest.raises(UnsupportedInstructionError, match="not to do") as caught:
        goal_sequence(sentence)
    assert caught.value.kind == "negated"


@pytest.mark.parametrize("sentence", ["is the ball in the box?", "where is the duck", "what is on the book?"])
def test_questions_are_refused(sentence):
    with pytest.raises(UnsupportedInstructionError, match="question") as caught:
        goal_sequence(sentence)
    assert caught.value.kind == "question"


def test_a_polite_request_is_an_instruction():
    assert triples("could you put the cube in the tray?") == [("cube", "in", "tray")]


@pytest.mark.parametrize(("sentence", "clause"), [("put the duck in the box and then sing a song", "sing a song"),
                                                  ("put the duck in the box, then put the ball into",
                                                   "put the ball into")])
def test_a_clause_without_a_goal_is_named(sentence, clause):
    with pytest.raises(ClauseError) as caught:
        goal_sequence(sentence)
    assert caught.value.clause == clause and repr(clause) in str(caught.value)


def test_dev_set_reads_as_annotated():
    # The tuning set; the held-out set is only scored by benchmarks/sequence_accuracy.py.
    rows = [json.loads(line) for line in DEV.read_text().splitlines()]
    wrong = []
    for row in rows:
        if "goals" in row:
            got = [[g.subject, g.relation, g.object] for g in goal_sequence(row["sentence"])]
            if got != row["goals"]:
                wrong.append(row["sentence"])
        else:
            with pytest.raises(ParseError):
                goal_sequence(row["sentence"])
    assert wrong == []


def test_goals_are_goal_dataclasses():
    assert all(isinstance(g, Goal) for g in goal_sequence("put the cube in the box, then the ball on the book"))


def test_a_full_stop_ends_a_clause_so_a_pronoun_clause_is_not_dropped():
    assert triples("place the cube behind the tray, next set it in front of the tray. move the duck into the tray") == [
        ("cube", "behind", "tray"), ("cube", "in front of", "tray"), ("duck", "in", "tray")]
