"""The on-disk format of a narrated-demonstration dataset, shared by the generator and `ingest`.

One folder per dataset::

    meta/info.json        format_version, fps, image_size, camera, generator config, seed, split
    meta/episodes.jsonl   one JSON object per video: id, seed, frame count, objects; ``gt_demos``
                          (ground truth, simulated data only)
    videos/<id>.mp4       the demonstration video (H.264 via imageio-ffmpeg; audio muxed with --audio)
    narration/<id>.vtt    WebVTT, one cue per utterance, timed to its demonstration
    audio/<id>.wav        the narration spoken (only with --audio)
    frames/<id>.parquet   per frame of one video: video_id, frame_index, time, boxes; from version 2
                          (simulated data) gripper_state and gripper_command; gt_* columns
    frames.parquet        all videos' frame tables, concatenated when the dataset is complete

Columns whose name starts with ``gt_`` (and the ``gt_demos`` field of an episode) are simulator
ground truth, for evaluation only: training code reads them never.

Every file is written to a temporary name in its final folder and renamed into place, so no
half-written file is ever visible under its real name.

This module holds the format's constants, its writers (atomic, through `narrated.atomic`) and WebVTT; the
mp4 encoder and decoder are `narrated.demos.video_io`, the checked reader of a dataset folder
`narrated.demos.dataset.NVDDataset`. Their public names are importable from here too.
"""

from __future__ import annotations

import importlib
import os
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from narrated.atomic import atomic_path, write_json
from narrated.errors import NarratedError

#: 2: simulated frames record the robot: ``gripper_state`` (x, y, z of the fingertips in m, finger opening
#: in rad) and ``gripper_command`` (the teacher's commanded x, y, z and 1.0 closed / 0.0 open).
FORMAT_VERSION = 2
#: Versions `NVDDataset` opens (version 1 lacks the gripper columns; `narrated export` says so).
READABLE_VERSIONS = (1, 2)
#: Per-frame robot columns of format 2 (absent from version 1 and from ingested real videos).
GRIPPER_COLUMNS = ("gripper_state", "gripper_command")


class DatasetError(NarratedError):
    """A dataset folder is missing something, is of another version, or is corrupt."""


@dataclass(frozen=True)
class Cue:
    """One timed utterance of the narration.

    Attributes:
        start: start time in seconds.
        end: end time in seconds (> start).
        text: the utterance.
    """

    start: float
    end: float
    text: str


# ---------------------------------------------------------------------------------------------- writing


def write_info(root: str | os.PathLike, info: dict[str, Any]) -> None:
    """Write ``meta/info.json``; `format_version` is set here, never by the caller."""
    write_json(Path(root) / "meta" / "info.json", {**info, "format_version": FORMAT_VERSION})


def format_timestamp(seconds: float) -> str:
    """WebVTT timestamp ``HH:MM:SS.mmm``."""
    millis = int(round(seconds * 1000))
    hours, millis = divmod(millis, 3_600_000)
    minutes, millis = divmod(millis, 60_000)
    secs, millis = divmod(millis, 1000)
    return f"{hours:02d}:{minutes:02d}:{secs:02d}.{millis:03d}"


def write_vtt(path: str | os.PathLike, cues: list[Cue]) -> None:
    """Write cues as a WebVTT file, atomically."""
    lines = ["WEBVTT", ""]
    for index, cue in enumerate(cues, start=1):
        lines += [str(index), f"{format_timestamp(cue.start)} --> {format_timestamp(cue.end)}", cue.text, ""]
    with atomic_path(path) as tmp:
        tmp.write_text("\n".join(lines), encoding="utf-8")


def write_table(path: str | os.PathLike, table) -> None:
    """Write a pyarrow Table as Parquet, atomically."""
    import pyarrow.parquet as pq

    with atomic_path(path) as tmp:
        pq.write_table(table, tmp)


def box_struct_type():
    """The pyarrow type of one detected/segmented box."""
    import pyarrow as pa

    return pa.struct(
        [
            ("object_id", pa.int32()),
            ("label", pa.string()),
            ("x1", pa.float32()),
            ("y1", pa.float32()),
            ("x2", pa.float32()),
            ("y2", pa.float32()),
        ]
    )


# ---------------------------------------------------------------------------------------------- reading


def read_vtt(path: str | os.PathLike) -> list[Cue]:
    """Read a WebVTT file into cues (via webvtt-py)."""
    try:
        text = Path(path).read_text(encoding="utf-8-sig")
    except UnicodeDecodeError as error:
        raise DatasetError(f"{path}: not UTF-8 text ({error.reason}); re-save it as UTF-8") from error
    return parse_vtt(text, str(path))


def parse_vtt(text: str, source: str = "narration") -> list[Cue]:
    """The cues of WebVTT text (a file already read: `read_vtt`, a transcript read from a pipe); `source` names it
    in messages."""
    import webvtt

    timings = _cue_timing_lines(text, source)
    try:
        captions = webvtt.from_string(text)
    except Exception as error:  # webvtt raises several types for malformed files
        raise DatasetError(f"{source}: not a readable WebVTT file ({error}); regenerate or re-ingest it") from error
    if len(captions) != len(timings):  # webvtt-py drops a cue it cannot read without a word
        raise DatasetError(f"{source}: {len(timings)} cue timing lines but {len(captions)} cues could be read; "
                           "check each cue's text and blank lines, or regenerate / re-ingest it")
    # webvtt-py's *_in_seconds properties round to whole seconds; parse the stamps ourselves.
    return [Cue(parse_timestamp(c.start), parse_timestamp(c.end), " ".join(c.text.split())) for c in captions]


_STAMP = r"(?:\d+:)?[0-5]\d:[0-5]\d[.,]\d{3}"
_TIMING = re.compile(rf"^\s*({_STAMP})\s+-->\s+({_STAMP})(?:\s+.*)?$")


def _cue_timing_lines(text: str, source: str) -> list[int]:
    """Line numbers of the cue timing lines of WebVTT text; a malformed one raises `DatasetError`."""
    numbers = []
    for number, line in enumerate(text.splitlines(), start=1):
        if "-->" not in line:
            continue
        if not _TIMING.match(line):
            raise DatasetError(f"{source}:{number}: malformed cue timing {line.strip()!r}; write it as "
                               "HH:MM:SS.mmm --> HH:MM:SS.mmm")
        numbers.append(number)
    return numbers


def parse_timestamp(stamp: str) -> float:
    """Seconds from a WebVTT/SRT timestamp: ``[HH:]MM:SS.mmm`` (``,`` accepted for SRT)."""
    parts = stamp.strip().replace(",", ".").split(":")
    seconds = 0.0
    for part in parts:
        seconds = seconds * 60 + float(part)
    return seconds


#: Public names of the video and dataset modules, importable from here as before the split.
_MOVED = {**{name: "narrated.demos.video_io" for name in ("VideoError", "read_video_frames", "verify_video",
                                                           "write_video")},
          "NVDDataset": "narrated.demos.dataset"}


def __getattr__(name: str) -> Any:
    if name in _MOVED:
        return getattr(importlib.import_module(_MOVED[name]), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
