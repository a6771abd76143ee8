"""Transcript readers (WebVTT, SRT, word-timed JSON) and their one-line errors."""

from __future__ import annotations

import json

import pytest

from narrated.demos.format import Cue, DatasetError, write_vtt
from narrated.demos.transcripts import (
    TranscriptError,
    Word,
    cues_from_words,
    extend_cues,
    read_transcript,
    validate_cues,
)

CUES = [Cue(0.5, 2.25, "I am putting the cube in the box"), Cue(3.0, 4.5, "now the duck goes on the book")]

SRT = """1
00:00:00,500 --> 00:00:02,250
I am putting the <i>cube</i>
in the box

2
00:00:03,000 --> 00:00:04,500
now the duck goes on the book
"""


def whisper_json(cues_words: list[list[tuple[float, float, str]]]) -> dict:
    segments = []
    for words in cues_words:
        segments.append(
            {
                "id": len(segments),
                "start": words[0][0],
                "end": words[-1][1],
                "text": "".join(w for _, _, w in words),
                "words": [{"start": s, "end": e, "word": w, "probability": 0.9} for s, e, w in words],
            }
        )
    return {"language": "en", "segments": segments}


def assert_one_line(error: pytest.ExceptionInfo) -> str:
    message = str(error.value)
    assert "\n" not in message and message
    return message


def test_vtt_round_trip(tmp_path):
    path = tmp_path / "narration.vtt"
    write_vtt(path, CUES)
    assert read_transcript(path, duration=5.0) == CUES


def test_srt_with_markup_and_line_breaks(tmp_path):
    path = tmp_path / "narration.srt"
    path.write_text(SRT, encoding="utf-8")
    assert read_transcript(path) == CUES


def test_word_json_is_cut_at_sentence_ends_and_pauses(tmp_path):
    words = [
        [(0.5, 0.7, " I"), (0.7, 0.9, " am"), (0.9, 1.3, " putting"), (1.3, 1.5, " the"), (1.5, 1.8, " cube"),
         (1.8, 1.9, " in"), (1.9, 2.0, " the"), (2.0, 2.25, " box"), (3.0, 3.2, " now"), (3.2, 3.4, " the"),
         (3.4, 3.7, " duck"), (3.7, 3.9, " goes"), (3.9, 4.0, " on"), (4.0, 4.1, " the"), (4.1, 4.5, " book.")],
    ]  # fmt: skip
    path = tmp_path / "words.json"
    path.write_text(json.dumps(whisper_json(words)), encoding="utf-8")
    assert read_transcript(path) == [
        Cue(0.5, 2.25, "I am putting the cube in the box"),  # the 0.75 s pause cuts it
        Cue(3.0, 4.5, "now the duck goes on the book."),
    ]


def test_json_segments_without_words_and_bare_lists(tmp_path):
    path = tmp_path / "segments.json"
    path.write_text(json.dumps([{"start": c.start, "end": c.end, "text": f" {c.text} "} for c in CUES]), "utf-8")
    assert read_transcript(path) == CUES


def test_sentence_end_cuts_without_a_pause():
    words = [Word(0.0, 0.2, "Cube"), Word(0.2, 0.5, "in."), Word(0.5, 0.7, "Duck"), Word(0.7, 0.9, "on!")]
    assert [c.text for c in cues_from_words(words)] == ["Cube in.", "Duck on!"]
    assert cues_from_words(words, pause=0.6)[1].start == 0.5


def test_extend_cues_to_next_start_and_video_end():
    assert extend_cues(CUES, duration=6.0) == [Cue(0.5, 3.0, CUES[0].text), Cue(3.0, 6.0, CUES[1].text)]


@pytest.mark.parametrize(
    ("cues", "fragment"),
    [
        ([], "no cues"),
        ([Cue(0, 1, "   ")], "has no text"),
        ([Cue(2, 1, "backwards")], "ends before it starts"),
        ([Cue(-1, 1, "negative")], "starts before 0"),
        ([Cue(2, 3, "b"), Cue(0, 1, "a")], "time order"),
        ([Cue(0, 2, "a"), Cue(1, 3, "b")], "overlaps cue 1"),
        ([Cue(0, 9, "too long")], "after the video's end"),
    ],
)
def test_validation_errors_are_one_line_and_say_what_to_fix(cues, fragment):
    with pytest.raises(TranscriptError) as error:
        validate_cues(cues, duration=5.0, source="talk.vtt")
    message = assert_one_line(error)
    assert fragment in message and message.startswith("talk.vtt")
    assert isinstance(error.value, DatasetError)


def test_small_overrun_is_clipped_to_the_video():
    assert validate_cues([Cue(0, 5.05, "x")], duration=5.0) == [Cue(0, 5.0, "x")]


def test_non_utf8_file(tmp_path):
    path = tmp_path / "latin1.srt"
    path.write_bytes(SRT.replace("cube", "cubé").encode("latin-1"))
    with pytest.raises(TranscriptError) as error:
        read_transcript(path)
    message = assert_one_line(error)
    assert "not UTF-8" in message and "line 3" in message and "re-save" in message


def test_utf8_bom_is_fine(tmp_path):
    path = tmp_path / "bom.srt"
    path.write_bytes(b"\xef\xbb\xbf" + SRT.encode("utf-8"))
    assert read_transcript(path) == CUES


@pytest.mark.parametrize(
    ("name", "content", "fragment"),
    [
        ("empty.vtt", "WEBVTT\n\n", "no cues"),
        ("empty.srt", "", "no cues"),
        ("broken.srt", "hello\nworld\n", "not a valid SRT"),
        ("broken.json", "{", "not valid JSON"),
        ("shape.json", '{"text": "hi"}', "faster-whisper's shape"),
        ("untimed.json", '{"segments": [{"text": "hi", "words": [{"word": "hi"}]}]}', "numeric 'start'"),
        ("notes.txt", "hello", "unknown transcript format"),
        ("past.vtt", "WEBVTT\n\n00:00:01.000 --> 00:01:00.000\nthe cube is in the box\n", "after the video's end"),
        ("overlap.srt", SRT.replace("00:00:03,000", "00:00:02,000"), "overlaps cue 1"),
    ],
)
def test_bad_files(tmp_path, name, content, fragment):
    path = tmp_path / name
    path.write_text(content, encoding="utf-8")
    with pytest.raises(TranscriptError) as error:
        read_transcript(path, duration=10.0)
    assert fragment in assert_one_line(error)


def test_missing_file(tmp_path):
    with pytest.raises(TranscriptError, match="no such transcript file"):
        read_transcript(tmp_path / "nope.vtt")
