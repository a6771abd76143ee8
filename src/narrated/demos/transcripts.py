"""Read and check the transcript of a real narrated video: WebVTT, SRT, or word-timed JSON.

Formats, chosen by the file's suffix:

* ``.vtt`` — WebVTT, one cue per utterance (read by `narrated.demos.format.read_vtt`).
* ``.srt`` — SubRip, one subtitle per utterance (read by the ``srt`` package); markup tags are dropped.
* ``.json`` — faster-whisper's shape: ``{"segments": [{"start", "end", "text", "words": [{"word",
  "start", "end"}, ...]}, ...]}``, a bare list of such segments, or ``{"words": [...]}``. When words are
  present, utterances are cut from them at sentence ends and pauses (`cues_from_words`); otherwise each
  segment is one utterance.

The file may be a named pipe (``mkfifo``, ``<(...)`` in bash: read as a stream, its format sniffed from its first
line when its name has no suffix), UTF-8 (with or without a byte-order mark) or UTF-16 / UTF-32 (with or without
one: sniffed from where the zero bytes fall), at most `MAX_TRANSCRIPT_BYTES` long and, as JSON, nested at most
`MAX_JSON_DEPTH` deep. Every reader ends with `validate_cues`, whose errors are one line that says what to fix.
"""

from __future__ import annotations

import json
import math
import os
import re
import select
import stat
from dataclasses import dataclass
from pathlib import Path

from narrated.config.ingest import DEFAULT_PAUSE
from narrated.demos.format import Cue, DatasetError, format_timestamp, parse_vtt

#: Suffixes `read_transcript` understands.
TRANSCRIPT_SUFFIXES = (".vtt", ".srt", ".json")
#: The longest transcript read, in bytes: an hour of narration is well under 1 MiB, so more is another file.
MAX_TRANSCRIPT_BYTES = 16 * 2**20
#: The deepest JSON nesting read: faster-whisper's shape is 4 levels deep (object, segments, segment, words).
MAX_JSON_DEPTH = 32
#: Seconds to wait for a named pipe's writer to send the first bytes (a pipe nobody writes would wait forever).
PIPE_WAIT_S = 60.0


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
    stream = _is_stream(path)
    if suffix not in TRANSCRIPT_SUFFIXES and not stream:
        raise TranscriptError(
            f"{path}: unknown transcript format {suffix or '(no suffix)'!r}; "
            f"give a {', '.join(TRANSCRIPT_SUFFIXES)} file"
        )
    text = read_text(path)
    if suffix not in TRANSCRIPT_SUFFIXES:  # a pipe such as /dev/fd/63: its first characters say which format
        suffix = sniff_format(text, str(path))
    if suffix == ".vtt":
        try:
            cues = parse_vtt(text, str(path))
        except DatasetError as error:
            raise TranscriptError(str(error)) from error
    elif suffix == ".srt":
        cues = parse_srt(text, source=str(path))
    else:
        cues = parse_word_json(text, source=str(path), pause=pause)
    return validate_cues(cues, duration=duration, source=str(path))


def _is_stream(path: Path) -> bool:
    """Whether `path` is a named pipe or a character device (``/dev/stdin``): read once, as a stream."""
    try:
        mode = path.stat().st_mode
    except OSError:
        return False
    return stat.S_ISFIFO(mode) or stat.S_ISCHR(mode)


def sniff_format(text: str, source: str = "transcript") -> str:
    """The suffix of the format `text` is written in (``.vtt``, ``.json``, ``.srt``), from its first characters."""
    head = text.lstrip()
    if not head:
        raise TranscriptError(f"{source}: the transcript is empty; nothing was written to it")
    if head.startswith("WEBVTT"):
        return ".vtt"
    if head.startswith(("{", "[")):
        return ".json"
    if re.match(r"\d+\s*\n\s*\d", head):
        return ".srt"
    raise TranscriptError(f"{source}: cannot tell the transcript's format (not WebVTT, SRT or JSON by its first "
                          "line); give a file named .vtt, .srt or .json")


def read_text(path: Path) -> str:
    """The file's text (a named pipe read as a stream): UTF-8, or UTF-16 / UTF-32 with or without a byte-order mark
    (`decode_text`), at most `MAX_TRANSCRIPT_BYTES`."""
    try:
        data = _read_bytes(path)
    except FileNotFoundError as error:
        raise TranscriptError(f"{path}: no such transcript file; check the --transcript path") from error
    except IsADirectoryError as error:
        raise TranscriptError(f"{path} is a folder, not a transcript file; check the --transcript path") from error
    except OSError as error:
        raise TranscriptError(f"{path}: cannot read the transcript ({error.strerror})") from error
    return decode_text(data, str(path))


def _read_bytes(path: Path) -> bytes:
    """The bytes of a file or a pipe, refused past `MAX_TRANSCRIPT_BYTES`; a pipe's writer is waited for
    `PIPE_WAIT_S` seconds at most."""
    too_long = (f"{path}: the transcript is longer than {MAX_TRANSCRIPT_BYTES // 2**20} MiB; an hour of narration "
                "is under 1 MiB: check that this is the transcript (not a video or an archive)")
    fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK)
    try:
        mode = os.fstat(fd).st_mode
        if stat.S_ISDIR(mode):
            raise IsADirectoryError(21, "Is a directory", str(path))
        if stat.S_ISREG(mode) and os.fstat(fd).st_size > MAX_TRANSCRIPT_BYTES:
            raise TranscriptError(too_long)
        if stat.S_ISFIFO(mode):
            poller = select.poll()
            poller.register(fd, select.POLLIN | select.POLLHUP)
            if not poller.poll(int(PIPE_WAIT_S * 1000)):
                raise TranscriptError(f"{path}: a named pipe that nothing wrote to in {PIPE_WAIT_S:g} s; start the "
                                      "program that writes it, or give a transcript file")
        os.set_blocking(fd, True)
        chunks, size = [], 0
        while chunk := os.read(fd, 1 << 20):
            chunks.append(chunk)
            size += len(chunk)
            if size > MAX_TRANSCRIPT_BYTES:
                raise TranscriptError(too_long)
        return b"".join(chunks)
    finally:
        os.close(fd)


#: Byte-order marks, longest first (UTF-32 LE's begins with UTF-16 LE's).
_BOMS = ((b"\xef\xbb\xbf", "utf-8-sig"), (b"\xff\xfe\x00\x00", "utf-32"), (b"\x00\x00\xfe\xff", "utf-32"),
         (b"\xff\xfe", "utf-16"), (b"\xfe\xff", "utf-16"))


def decode_text(data: bytes, source: str = "transcript") -> str:
    """`data` as text: by its byte-order mark; else UTF-16 or UTF-32 if its zero bytes fall where those encodings
    put them (text mostly in ASCII, as a transcript is); else UTF-8."""
    codec = next((name for bom, name in _BOMS if data.startswith(bom)), None) or _sniff_wide(data) or "utf-8"
    try:
        text = data.decode(codec)
    except UnicodeDecodeError as error:
        line = data[: error.start].count(b"\n") + 1
        named = "UTF-8" if codec == "utf-8" else codec.upper().replace("-SIG", "")
        raise TranscriptError(
            f"{source}: not {named} text (byte 0x{data[error.start]:02x} on line {line}); re-save the file as UTF-8"
        ) from error
    if "\x00" in text:
        raise TranscriptError(f"{source}: holds NUL bytes, so it is not a text file (a binary or a damaged file); "
                              "give the transcript, saved as UTF-8")
    return text


def _sniff_wide(data: bytes) -> str | None:
    """``utf-32-le`` / ``-be`` or ``utf-16-le`` / ``-be`` when the zero bytes of `data`'s start fall in one of
    their patterns (mostly-ASCII text: every 2nd or 3 of every 4 bytes zero); None otherwise."""
    head = data[:4096]
    if b"\x00" not in head:
        return None

    def zeros(offset: int, step: int) -> float:
        column = head[offset::step]
        return column.count(0) / max(len(column), 1)

    if len(head) >= 4 and len(data) % 4 == 0:
        if min(zeros(1, 4), zeros(2, 4), zeros(3, 4)) > 0.9:
            return "utf-32-le"
        if min(zeros(0, 4), zeros(1, 4), zeros(2, 4)) > 0.9:
            return "utf-32-be"
    if len(head) >= 2 and len(data) % 2 == 0:
        if zeros(1, 2) > 0.6 and zeros(0, 2) < 0.1:
            return "utf-16-le"
        if zeros(0, 2) > 0.6 and zeros(1, 2) < 0.1:
            return "utf-16-be"
    return None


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
    depth = _json_depth(text)
    if depth > MAX_JSON_DEPTH:
        raise TranscriptError(f"{source}: JSON nested {depth} levels deep, more than the {MAX_JSON_DEPTH} read; "
                              "a transcript is 4 deep (segments, words): give faster-whisper's shape")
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
        for number, segment in enumerate(segments, 1):
            if not isinstance(segment, dict) or not isinstance(segment.get("words") or [], list):
                raise TranscriptError(f"{source}: segment {number} is not an object whose 'words' is a list of "
                                      "word objects (faster-whisper's shape)")
        words = [_word(w, source, n) for n, s in enumerate(segments, 1) for w in (s.get("words") or [])]
        for previous, word in zip(words, words[1:], strict=False):
            if word.start < previous.start:
                raise TranscriptError(f"{source}: the word {word.text.strip()!r} at {word.start:g} s comes after "
                                      f"{previous.text.strip()!r} at {previous.start:g} s; list words in time order")
        return cues_from_words(words, pause=pause)
    return [_segment_cue(s, source, n) for n, s in enumerate(segments, start=1)]


def _json_depth(text: str) -> int:
    """The deepest nesting of ``[`` / ``{`` in JSON `text` (brackets inside strings not counted); counted before
    parsing, since Python's parser overflows its stack on very deep input."""
    depth = deepest = 0
    for token in re.finditer(r'"(?:[^"\\]|\\.)*"|[\[\]{}]', text):
        char = token.group()
        if char in "[{":
            depth += 1
            deepest = max(deepest, depth)
        elif char in "]}":
            depth -= 1
    return deepest


def _number(item: dict, key: str, source: str, what: str) -> float:
    value = item.get(key)
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise TranscriptError(f"{source}: {what} has no numeric {key!r}; every word and segment needs start and end")
    try:
        seconds = float(value)  # an integer of 400 digits does not fit a float
    except OverflowError:
        seconds = math.inf
    if not math.isfinite(seconds) or seconds < 0:
        shown = repr(value) if isinstance(value, float) or abs(value) < 10**18 else "a huge number"
        raise TranscriptError(f"{source}: {what} has {key} {shown}; times must be finite and at least 0 s")
    return seconds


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
