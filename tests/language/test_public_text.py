"""Issue 23: constructions of text copied from public datasets (captions, robot instructions), several
goals in one utterance, negation, and the parser's confidence.

Scores on the public sets are `benchmarks/parser_accuracy.py`'s; these tests pin one case per behaviour.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from narrated.demos.format import Cue
from narrated.demos.ingest import VideoInfo, narration_segments
from narrated.goals import Goal
from narrated.language import (
    UNSURE,
    MultipleGoalsError,
    NegatedRelationError,
    ParseError,
    UnsupportedRelationError,
    UnsureParseError,
    demonstration_goals,
    parse,
    parse_all,
    parse_goal,
)

PUBLIC = Path(__file__).parent / "data" / "public"
SOURCES = {"coco", "libero", "calvin", "alfred", "bridge", "flickr30k", "teach", "langtable"}


@pytest.mark.parametrize(
    ("sentence", "goal"),
    [
        # a participle or gerund between the subject and the relation
        ("a kid skiing on the snow", ("kid", "on", "snow")),
        ("the robot arm pushing the cube behind the mug", ("cube", "behind", "mug")),
        # framings
        ("an image shows a red cube on top of the book", ("red cube", "on", "book")),
        ("a fish eye view of a statue in front of a columned building", ("statue", "in front of", "columned building")),
        ("in this photo the spoon is inside the cup", ("spoon", "in", "cup")),
        # post-nominal modifiers, and a relation that only describes the subject
        ("the duck wearing a hat is now behind the box", ("duck", "behind", "box")),
        ("the bottle of water next to the lamp goes into the bag", ("bottle of water", "in", "bag")),
        # possessives, numbers, "onto the top of"
        ("Sarah's mug goes on the coaster", ("sarah 's mug", "on", "coaster")),
        ("put block 9 on top of block 3", ("block 9", "on", "block 3")),
        ("put the mug onto the top of the box", ("mug", "on", "box")),
        # a source location before the goal
        ("take the apple on the table into the basket", ("apple", "in", "basket")),
        ("pick up the black bowl next to the ramekin and place it on the plate", ("black bowl", "on", "plate")),
        # goals stated as a scene, and a pronoun for the object
        ("a box with a duck behind it", ("duck", "behind", "box")),
        ("a vase filled with yellow and red flowers", ("yellow and red flowers", "in", "vase")),
        ("open the top drawer of the cabinet and put the bowl in it", ("bowl", "in", "top drawer")),
        ("turn on the stove and put the moka pot on it", ("moka pot", "on", "stove")),
        # time, manner and clothes are no objects
        ("elephant standing in a zoo enclosure on a sunny day", ("elephant", "in", "zoo enclosure")),
        # a region of an object is that object; commands without determiners (BridgeData)
        ("place the brush on the left edge of the table", ("brush", "on", "table")),
        ("put the sushi in the back corner of the table", ("sushi", "on", "table")),
        ("put the yellow cloth partly on the green object's left side", ("yellow cloth", "on", "green object")),
        ("put the sweet potato on the stove top", ("sweet potato", "on", "stove top")),
        ("put knife on cutting board", ("knife", "on", "cutting board")),
        ("put can in pot", ("can", "in", "pot")),
        ("place the blue measuring spoon on the orange towel", ("blue measuring spoon", "on", "orange towel")),
    ],
)
def test_constructions_of_public_text(sentence, goal):
    assert parse_goal(sentence) == Goal(*goal)


@pytest.mark.parametrize(
    "sentence",
    [
        "pick up the red block lying in the drawer",  # where it is, not where it goes
        "move to the island in front of the sink",  # where the narrator goes
        "turn on the lamp that is on the desk",
        "a woman is holding a video gaming controller",  # a person holding something is no containment
        "a man in an orange shirt",
        "put the napkin on the bottom right",  # a region with no object
        "move the spoon to the upper right side of stove",  # a region, not "right of"
        "stack blocks on top of each other",
        "Turn on the lamp, on the edge of the desk.",  # the clause before says what is done
    ],
)
def test_relations_that_state_no_goal_are_refused(sentence):
    with pytest.raises(ParseError) as error:
        parse(sentence)
    assert not isinstance(error.value, UnsupportedRelationError)


@pytest.mark.parametrize(
    ("sentence", "relation"),
    [
        ("the cup is not in the box", "in"),
        ("the duck is no longer behind the bowl", "behind"),
        ("don't put the mug on the book", "on"),
        ("the can isn't to the left of the tray", "left of"),
    ],
)
def test_a_negated_relation_is_never_read_as_the_goal(sentence, relation):
    with pytest.raises(NegatedRelationError) as error:
        parse(sentence)
    assert error.value.relation == relation
    assert "negated" in str(error.value)


def test_a_negated_relation_gives_way_to_the_stated_goal():
    assert parse_goal("not in the bowl, put the orange on the plate") == Goal("orange", "on", "plate")


@pytest.mark.parametrize(
    ("sentence", "goals"),
    [
        ("put both the apple and the pear in the basket", [("apple", "in", "basket"), ("pear", "in", "basket")]),
        ("put the cup in the box and the duck on the book", [("cup", "in", "box"), ("duck", "on", "book")]),
        (
            "put the white mug on the plate and put the chocolate pudding to the right of the plate",
            [("white mug", "on", "plate"), ("chocolate pudding", "right of", "plate")],
        ),
        (
            "Place the tea pot on the middle shelf, to the left of the glass container.",
            [("tea pot", "on", "middle shelf"), ("tea pot", "left of", "glass container")],
        ),
    ],
)
def test_several_goals_are_split_by_parse_all_and_refused_by_parse(sentence, goals):
    assert [parsed.goal for parsed in parse_all(sentence)] == [Goal(*goal) for goal in goals]
    with pytest.raises(MultipleGoalsError) as error:
        parse(sentence)
    assert [parsed.goal for parsed in error.value.goals] == [Goal(*goal) for goal in goals]
    assert f"{len(goals)} goals" in error.value.reason


@pytest.mark.parametrize(
    "sentence",
    [
        "Put the tea kettle on the shelf left of the clear glass vase",  # describes the shelf
        "Put the knife on the counter near the soap.",
        "Put two scoops in the top drawer to the left of the stove.",
    ],
)
def test_a_relation_describing_the_object_is_no_second_goal(sentence):
    assert len(parse_all(sentence)) == 1


def test_confidence_is_high_where_the_parse_is_plain_and_low_where_it_guesses():
    assert parse("put the red cube in the bowl").confidence == 1.0
    guessed = parse("a woman with a red umbrella with white dots on a bench")
    assert guessed.confidence < UNSURE
    assert 0.0 < guessed.confidence < 1.0


def test_the_ingest_splits_several_goals_and_drops_unsure_ones_with_a_note():
    cues = [
        Cue(0.0, 1.0, "put the red cube in the bowl"),
        Cue(1.0, 2.0, "a woman with a red umbrella with white dots on a bench"),
        Cue(2.0, 3.0, "put the cup in the box and the duck on the book"),
        Cue(3.0, 4.0, "put the cup in the box and then put it on the book"),
    ]
    info = VideoInfo(n_frames=40, fps=10.0, width=64, height=48, has_audio=True)
    segments = narration_segments(cues, info, k=2)
    assert len(segments) == 5  # the two-goal utterance is two demonstrations
    assert segments[0]["goal"] == {"subject": "red cube", "relation": "in", "object": "bowl"}
    assert segments[0]["parse_confidence"] == 1.0 and "goal_of" not in segments[0]
    assert segments[1]["goal"] is None and "unsure parse" in segments[1]["parse_error"]
    cup, duck = segments[2], segments[3]
    assert cup["goal"] == {"subject": "cup", "relation": "in", "object": "box"} and cup["goal_of"] == [1, 2]
    assert duck["goal"] == {"subject": "duck", "relation": "on", "object": "book"} and duck["goal_of"] == [2, 2]
    for key in ("utterance", "start_frame", "end_frame", "negative_frames", "positive_frames"):
        assert cup[key] == duck[key]  # both goals hold at the segment's end, neither at its start
    moved_twice = segments[4]
    assert moved_twice["goal"] is None and "2 places" in moved_twice["parse_error"]


def test_demonstration_goals_refuse_guesses_and_one_object_in_two_places():
    assert [p.goal for p in demonstration_goals("put both the apple and the pear in the basket")] == [
        Goal("apple", "in", "basket"),
        Goal("pear", "in", "basket"),
    ]
    with pytest.raises(UnsureParseError) as unsure:
        demonstration_goals("a woman with a red umbrella with white dots on a bench")
    assert unsure.value.parsed.confidence < UNSURE
    with pytest.raises(MultipleGoalsError, match="which one holds at the end is not known"):
        demonstration_goals("place the tea pot on the middle shelf, to the left of the glass container")


@pytest.mark.parametrize("name", ["tuning", "held_out", "fresh", "fresh2", "fresh3", "fresh4", "fresh5"])
def test_public_sets_are_well_formed_and_cite_a_source(name):
    lines = [line for line in (PUBLIC / f"{name}.txt").read_text(encoding="utf-8").splitlines() if line.strip()]
    assert len(lines) >= (150 if name != "fresh2" else 90)
    for line in lines:
        body, _, source = line.rpartition(" @ ")
        assert body and source.split(":")[0] in SOURCES, line
        sentence, _, expectation = body.partition(" | ")
        assert sentence and expectation, line
        if not expectation.startswith("!"):
            for goal in expectation.split(" ; "):
                Goal(*[field.strip() for field in goal.split("|")])
