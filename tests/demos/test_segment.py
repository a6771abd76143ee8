"""Segmentation of timed utterances into demonstrations."""

from __future__ import annotations

import pytest

from narrated.demos.format import Cue
from narrated.demos.segment import Segment, segment


def test_new_segment_where_utterance_changes():
    cues = [Cue(0.0, 1.0, "put the cube in the box"), Cue(1.0, 2.0, "put the duck on the book")]
    first, second = segment(cues, n_frames=20, fps=10, k=2)
    assert (first.utterance, first.start_frame, first.end_frame) == ("put the cube in the box", 0, 10)
    assert (second.utterance, second.start_frame, second.end_frame) == ("put the duck on the book", 10, 20)
    assert first.negative_frames == (0, 1) and first.positive_frames == (8, 9)
    assert second.negative_frames == (10, 11) and second.positive_frames == (18, 19)


def test_repeats_are_merged_even_across_a_gap():
    cues = [
        Cue(0.0, 1.0, "Put the cube in the box."),
        Cue(1.5, 2.0, "put the cube in the box"),  # same words: one demonstration
        Cue(2.0, 3.0, "now the duck goes on the book"),
    ]
    merged, other = segment(cues, n_frames=30, fps=10, k=3)
    assert merged.utterance == "Put the cube in the box."
    assert merged.frames == tuple(range(0, 10)) + tuple(range(15, 20))
    assert (merged.start, merged.end) == (0.0, 2.0)
    assert merged.positive_frames == (17, 18, 19)
    assert other.frames == tuple(range(20, 30))


def test_same_utterance_again_after_another_is_a_new_segment():
    cues = [Cue(0, 1, "a cube in the box"), Cue(1, 2, "a duck on the book"), Cue(2, 3, "a cube in the box")]
    assert [s.utterance for s in segment(cues, 30, 10)] == [
        "a cube in the box",
        "a duck on the book",
        "a cube in the box",
    ]


def test_frames_under_two_cues_or_none_are_dropped():
    cues = [Cue(0.0, 1.2, "the cube is in the box"), Cue(1.0, 2.0, "the duck is on the book")]
    first, second = segment(cues, n_frames=25, fps=10, k=1)
    assert first.frames == tuple(range(0, 10))
    assert second.frames == tuple(range(12, 20))  # 10, 11 are under both; 20..24 under none
    paired = set(first.frames) | set(second.frames)
    assert not paired & {10, 11, 20, 21, 22, 23, 24}


def test_cue_boundaries_use_frame_timestamps():
    # Frame i is at i / fps; a cue covers [start, end). 0.3 * 10 is 2.9999... in floating point.
    (only,) = segment([Cue(0.3, 0.6, "the cube is in the box")], n_frames=10, fps=10, k=1)
    assert only.frames == (3, 4, 5)


def test_short_segments_never_share_negatives_and_positives():
    (short,) = segment([Cue(0.0, 0.5, "the cube is in the box")], n_frames=10, fps=10, k=4)
    assert short.negative_frames == (0, 1) and short.positive_frames == (3, 4)
    (single,) = segment([Cue(0.0, 0.1, "the cube is in the box")], n_frames=10, fps=10, k=4)
    assert single.frames == (0,) and single.negative_frames == () and single.positive_frames == ()


def test_cues_outside_the_video_and_unsorted_input():
    cues = [Cue(2.0, 9.0, "second"), Cue(0.0, 1.0, "first"), Cue(50.0, 60.0, "after the end")]
    segments = segment(cues, n_frames=30, fps=10, k=2)
    assert [s.utterance for s in segments] == ["first", "second"]
    assert segments[-1].end_frame == 30


def test_k_is_configurable_and_segments_are_frozen():
    (one,) = segment([Cue(0, 2, "the cube is in the box")], n_frames=20, fps=10, k=5)
    assert len(one.negative_frames) == len(one.positive_frames) == 5
    assert isinstance(one, Segment)
    with pytest.raises(AttributeError):
        one.utterance = "changed"  # type: ignore[misc]


@pytest.mark.parametrize(("n_frames", "fps", "k"), [(-1, 10, 1), (10, 0, 1), (10, 10, 0)])
def test_bad_arguments(n_frames, fps, k):
    with pytest.raises(ValueError):
        segment([], n_frames, fps, k)


def test_no_cues_no_segments():
    assert segment([], n_frames=10, fps=10) == []
