"""Instructions that must never be carried out (issue 24 items 9 and 14): negated ones, questions, and words
the scene or catalogue cannot honour, refused in one line before anything moves (nothing written, not even
``--video``'s mp4)."""

from __future__ import annotations

import pytest
from reliability_harness import assert_one_line_error

CASES = [
    # negated: what not to do
    ("please don't move the cube into the bowl", "says what not to do"),
    ("put the duck in the box, but do not put the ball on the book", "'but do not put the ball on the book'"),
    ("never ever place the lego behind the tray", "says what not to do"),
    ("put the orange in the bowl and then don't touch it", "says what not to do"),
    # questions
    ("which box is the duck in?", "it is a question"),
    ("are the cube and the ball on the book", "it is a question"),
    ("the duck is in the box, right?", "it is a question"),
    # words that cannot be grounded
    ("put the gray cube in the red box", "there is no gray cube"),
    ("put the big duck in the box", "cannot tell objects apart by 'big'"),
    ("put the third cube on the book", "'third' picks one of several"),
    ("put four balls in the bowl", "'four' asks for a count"),
    ("put the wooden duck on the book", "cannot tell objects apart by 'wooden'"),
    ("put the blue red cube in the box", "names two colours"),
    ("put the ball in the green bowl, then put the cube in the red bowl and the duck in the bowl",
     "'bowl' could be the green bowl or the red bowl"),
    # a clause without a goal
    ("put the duck in the box, then wave", "the clause 'wave' states no goal"),
]


@pytest.mark.parametrize(("sentence", "message"), CASES, ids=[c[0][:40] for c in CASES])
def test_refused_before_anything_moves(cli, sentence, message):
    outcome = cli(["instruct", sentence, "--video", "out.mp4"])
    assert_one_line_error(outcome, "instruct", 2, message)
    assert not outcome.changed  # no video, no partial file
