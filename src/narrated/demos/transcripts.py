"""Read and check the transcript of a real narrated video: WebVTT, SRT, or word-timed JSON.

Formats, chosen by the file's suffix:

* ``.vtt`` — WebVTT, one cue per utterance (read by `narrated.demos.format.read_vtt`).
* ``.srt`` — SubRip, one subtitle per utterance (read by the ``srt`` package); markup tags are dropped.
* ``.json`` — faster-whisper's shape: ``{"segments": [{"start", "end", "text", "words": [{"word",
  "start", "end"}, ...]}, ...]}``, a bare list of such segments, or ``{"words": [...]}``. When words are
  present, utterances are cut from them at sentence ends and pauses (`cues_from_words`); otherwise each
  segment is one utterance.

Every reader ends with `validate_cues`, whose errors are one line that says what to fix.
"""

from __future__ import annotations

import json
import math
import os
import re
from dataclasses import dataclass
from pathlib import Path

from narrated.config.ingest import DEFAULT_PAUSE
from narrated.demos.format import Cue, DatasetError, format_timestamp, read_vtt

#: Suffixes `read_transcript` understands.
TRANSCRIPT_SUFFIXES = (".vtt", ".srt", ".json")


_SENTENCE_END = re.compile(r"[.!?][\"')\]]*$")
_TAG = re.compile(r"<[^>]*>")


class TranscriptError(DatasetError):
    """A transcript cannot be read or does not fit its video; the message says what to fix."""


@dataclass(frozen=True)
class Word:
    """One recognised word with its time span.

    Attributes:
        start: start time in seconds.
        end: end time in seconds.
        text: the word as recognised, possibly with punctuation (``" box."``).
    """

    start: float
    end: float
    text: str


def read_transcript(path: str | os.PathLike, duration: float | None = None, pause: float = DEFAULT_PAUSE) -> list[Cue]:
    """Read a transcript file into checked cues.

    Args:
        path: a ``.vtt``, ``.srt`` or ``.json`` file.
        duration: the video's length in seconds; cues must end within it (see `validate_cues`).
        pause: for word-timed JSON, the silence between words that ends an utterance.

    Returns:
        The cues, in time order.

    Raises:
        TranscriptError: unknown suffix, missing file, not UTF-8, malformed, or cues that fail
            `validate_cues`.
    """
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in TRANSCRIPT_SUFFIXES:
        raise TranscriptError(
            f"{path}: unknown transcript format {suffix or '(no suffix)'!r}; "
            f"give a {', '.join(TRANSCRIPT_SUFFIXES)} file"
        )
    text = read_text(path)
    if suffix == ".vtt":
        try:
            cues = read_vtt(path)
        except DatasetError as error:
            raise TranscriptError(str(error)) from error
    elif suffix == ".srt":
        cues = parse_srt(text, source=str(path))
    else:
        cues = parse_word_json(text, source=str(path), pause=pause)
    return validate_cues(cues, duration=duration, source=str(path))


def read_text(path: Path) -> str:
    """The file's text, decoded as UTF-8 (a byte-order mark is allowed)."""
    try:
        data = path.read_bytes()
    except FileNotFoundError as error:
        raise TranscriptError(f"{path}: no such transcript file; check the --transcript path") from error
    except OSError as error:
        raise TranscriptError(f"{path}: cannot read the transcript ({error.strerror})") from error
    try:
        return data.decode("utf-8-sig")
    except UnicodeDecodeError as error:
        line = data[: error.start].count(b"\n") + 1
        raise TranscriptError(
            f"{path}: not UTF-8 text (byte 0x{data[error.start]:02x} on line {line}); re-save the file as UTF-8"
        ) from error


def parse_srt(text: str, source: str = "transcript") -> list[Cue]:
    """Cues of an SRT document (markup such as ``<i>`` dropped)."""
    import srt

    try:
        subtitles = list(srt.parse(text))
    except srt.SRTParseError as error:
        raise TranscriptError(
            f"{source}: not a valid SRT file ({error}); check its numbering and timestamps"
        ) from error
    return [
        Cue(s.start.total_seconds(), s.end.total_seconds(), " ".join(_TAG.sub(" ", s.content).split()))
        for s in subtitles
    ]


def parse_word_json(text: str, source: str = "transcript", pause: float = DEFAULT_PAUSE) -> list[Cue]:
    """Cues of a word-timed JSON transcript in faster-whisper's shape (see the module docstring)."""
    try:
        data = json.loads(text)
    except json.JSONDecodeError as error:
        raise TranscriptError(f"{source}: not valid JSON ({error.msg} at line {error.lineno})") from error
    if isinstance(data, dict) and "words" in data and "segments" not in data:
        data = {"segments": [{"words": data["words"]}]}
    segments = data.get("segments") if isinstance(data, dict) else data
    if not isinstance(segments, list):
        raise TranscriptError(
            f"{source}: expected a list of segments or an object with 'segments' (faster-whisper's shape)"
        )
    if any(isinstance(s, dict) and s.get("words") for s in segments):
        words = [_word(w, source, n) for n, s in enumerate(segments, 1) for w in (s.get("words") or [])]
        for previous, word in zip(words, words[1:], strict=False):
            if word.start < previous.start:
                raise TranscriptError(f"{source}: the word {word.text.strip()!r} at {word.start:g} s comes after "
                                      f"{previous.text.strip()!r} at {previous.start:g} s; list words in time order")
        return cues_from_words(words, pause=pause)
    return [_segment_cue(s, source, n) for n, s in enumerate(segments, start=1)]


def _number(item: dict, key: str, source: str, what: str) -> float:
    value = item.get(key)
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise TranscriptError(f"{source}: {what} has no numeric {key!r}; every word and segment needs start and end")
    if not math.isfinite(value) or value < 0:
        raise TranscriptError(f"{source}: {what} has {key} {value!r}; times must be finite and at least 0 s")
    return float(value)


def _word(item, source: str, segment_number: int) -> Word:
    what = f"a word of segment {segment_number}"
    if not isinstance(item, dict) or not isinstance(item.get("word", item.get("text")), str):
        raise TranscriptError(f"{source}: {what} is not an object with a 'word' string")
    start, end = _number(item, "start", source, what), _number(item, "end", source, what)
    if end < start:
        raise TranscriptError(f"{source}: {what} {item.get('word', item.get('text'))!r} ends ({end:g} s) before it "
                              f"starts ({start:g} s); fix its times")
    return Word(start, end, item.get("word", item.get("text")))


def _segment_cue(item, source: str, number: int) -> Cue:
    what = f"segment {number}"
    if not isinstance(item, dict) or not isinstance(item.get("text"), str):
        raise TranscriptError(f"{source}: {what} is not an object with a 'text' string")
    return Cue(_number(item, "start", source, what), _number(item, "end", source, what), " ".join(item["text"].split()))


def cues_from_words(words: list[Word], pause: float = DEFAULT_PAUSE) -> list[Cue]:
    """Group timed words into utterances, cutting after a sentence end (. ! ?) and at pauses.

    Args:
        words: recognised words in time order.
        pause: a silence longer than this (seconds) between two words ends the utterance.

    Returns:
        One cue per utterance, from its first word's start to its last word's end.
    """
    cues, current = [], []
    for index, word in enumerate(words):
        if not word.text.strip():
            continue
        current.append(word)
        following = next((w for w in words[index + 1 :] if w.text.strip()), None)
        if following is None or _SENTENCE_END.search(word.text.strip()) or following.start - word.end > pause:
            text = " ".join(w.text.strip() for w in current)
            cues.append(Cue(current[0].start, max(w.end for w in current), text))
            current = []
    return cues


def validate_cues(
    cues: list[Cue], duration: float | None = None, source: str = "transcript", tolerance: float = 0.1
) -> list[Cue]:
    """Check that cues can narrate a video; return them with ends clipped to the video.

    Args:
        cues: the cues, in file order.
        duration: the video's length in seconds, or None to skip that check.
        source: what to call the transcript in messages (its path).
        tolerance: seconds a cue may run past the video's end (it is clipped to the end).

    Raises:
        TranscriptError: no cues; a cue without text, starting before 0, ending before it starts,
            starting before the previous one (out of order), overlapping it, or ending past the video.
    """
    if not cues:
        raise TranscriptError(f"{source}: the transcript has no cues; add at least one timed utterance")
    checked = []
    for number, cue in enumerate(cues, start=1):
        where = f"{source}: cue {number} ({format_timestamp(max(cue.start, 0.0))})"
        if not cue.text.strip():
            raise TranscriptError(f"{where} has no text; remove it or write the utterance")
        if cue.start < 0:
            raise TranscriptError(f"{where} starts before 0 s; fix its start time")
        if cue.end <= cue.start:
            raise TranscriptError(f"{where} {cue.text!r} ends before it starts; fix its end time")
        if checked:
            previous = checked[-1]
            if cue.start < previous.start:
                raise TranscriptError(
                    f"{where} starts before cue {number - 1} ({format_timestamp(previous.start)}); "
                    "list the cues in time order"
                )
            if cue.start < previous.end - 1e-3:
                raise TranscriptError(
                    f"{where} overlaps cue {number - 1}, which ends at {format_timestamp(previous.end)}; "
                    "make each cue end before the next one starts"
                )
        if duration is not None and cue.end > duration + tolerance:
            raise TranscriptError(
                f"{where} ends at {format_timestamp(cue.end)}, after the video's end at {format_timestamp(duration)}; "
                "trim the cue, or check that the transcript belongs to this video"
            )
        end = min(cue.end, duration) if duration is not None else cue.end
        checked.append(Cue(cue.start, max(end, cue.start + 1e-3), " ".join(cue.text.split())))
    return checked


def extend_cues(cues: list[Cue], duration: float) -> list[Cue]:
    """Stretch each utterance until the next one starts, and the last one to the video's end.

    Narrators speak at the start of a demonstration; the demonstration goes on after the words end, so
    its frames (and its positives, at the end) lie after the speech.

    Args:
        cues: checked cues, in time order.
        duration: the video's length in seconds.
    """
    starts = [cue.start for cue in cues[1:]] + [max(duration, cues[-1].end if cues else duration)]
    return [Cue(cue.start, max(cue.end, following), cue.text) for cue, following in zip(cues, starts, strict=True)]
