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
"""

from __future__ import annotations

import json
import math
import os
import re
import tempfile
from collections import Counter
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from narrated.errors import NarratedError, PathError, inside, plain_name

#: 2: simulated frames record the robot: ``gripper_state`` (x, y, z of the fingertips in m, finger opening
#: in rad) and ``gripper_command`` (the teacher's commanded x, y, z and 1.0 closed / 0.0 open).
FORMAT_VERSION = 2
#: Versions `NVDDataset` opens (version 1 lacks the gripper columns; `narrated export` says so).
READABLE_VERSIONS = (1, 2)
#: Per-frame robot columns of format 2 (absent from version 1 and from ingested real videos).
GRIPPER_COLUMNS = ("gripper_state", "gripper_command")

#: Box struct stored per object per frame: pixel coordinates, x right, y down, inclusive-exclusive.
BOX_FIELDS = ("object_id", "label", "x1", "y1", "x2", "y2")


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


@contextmanager
def atomic_path(path: str | os.PathLike) -> Iterator[Path]:
    """Yield a temporary path beside `path`; rename it onto `path` only if the block succeeds."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.stem}.", suffix=f".tmp{path.suffix}", dir=path.parent)
    os.close(fd)
    tmp_path = Path(tmp)
    try:
        yield tmp_path
        os.chmod(tmp_path, 0o644)  # mkstemp makes 0600 files; datasets are meant to be shared
        os.replace(tmp_path, path)
    finally:
        if tmp_path.exists():
            tmp_path.unlink()


def write_json(path: str | os.PathLike, data: Any) -> None:
    """Write `data` as indented JSON, atomically."""
    with atomic_path(path) as tmp:
        tmp.write_text(json.dumps(data, indent=2, sort_keys=True) + "\n", encoding="utf-8")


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


def write_video(path: str | os.PathLike, frames, fps: float, audio_path: str | os.PathLike | None = None) -> None:
    """Encode RGB frames (an iterable of (H, W, 3) uint8 arrays) as an mp4, atomically.

    With `audio_path` (a wav file) the audio is muxed in as AAC.
    """
    import imageio_ffmpeg

    with atomic_path(path) as tmp:
        writer, sent, size = None, 0, None
        for frame in frames:
            if writer is None:
                height, width = frame.shape[:2]
                size = (width, height)
                writer = imageio_ffmpeg.write_frames(
                    str(tmp),
                    (width, height),
                    fps=fps,
                    codec="libx264",
                    quality=None,
                    bitrate=None,
                    pix_fmt_out="yuv420p",
                    macro_block_size=1,
                    ffmpeg_log_level="error",
                    audio_path=None if audio_path is None else str(audio_path),
                    audio_codec=None if audio_path is None else "aac",
                    output_params=["-crf", "18", "-preset", "veryfast"],
                )
                writer.send(None)
            try:
                writer.send(frame.tobytes() if hasattr(frame, "tobytes") else bytes(frame))
            except (OSError, RuntimeError) as error:
                _encoder_failed(path, tmp, error)
            sent += 1
        if writer is None:
            raise ValueError(f"no frames to write to {path}")
        try:
            writer.close()
        except (OSError, RuntimeError) as error:
            _encoder_failed(path, tmp, error)
        verify_video(tmp, sent, size, name=path)


def _encoder_failed(path: str | os.PathLike, tmp: Path, error: BaseException) -> None:
    """Raise the real cause of an ffmpeg failure: a full disk as ENOSPC, anything else as `VideoError`."""
    import errno
    import shutil

    if shutil.disk_usage(tmp.parent).free < 16 * 2**20:
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(path)) from error
    detail = str(error).strip().splitlines()[-1] if str(error).strip() else type(error).__name__
    raise VideoError(f"{path}: ffmpeg could not encode the video ({detail}); check that the folder is writable "
                     "and the frames are (H, W, 3) uint8 with even H and W") from error


class VideoError(NarratedError):
    """A video could not be written, or what was written is not the video that was meant."""


def verify_video(path: str | os.PathLike, n_frames: int, size: tuple[int, int] | None,
                 name: str | os.PathLike | None = None) -> None:
    """Decode the mp4 at `path`; raise `VideoError` unless it has `n_frames` frames of (width, height) `size`."""
    import imageio_ffmpeg

    try:
        reader = imageio_ffmpeg.read_frames(str(path))
        meta = next(reader)
        reader.close()
        count, _ = imageio_ffmpeg.count_frames_and_secs(str(path))
    except (RuntimeError, StopIteration, OSError) as error:
        raise VideoError(f"{name or path}: the encoded video cannot be decoded ({_last_line(error)}); nothing was "
                         "kept (frames must be (H, W, 3) uint8 with even H and W)") from error
    if count != n_frames or (size is not None and tuple(meta["size"]) != tuple(size)):
        raise VideoError(f"{name or path}: the encoded video has {count} frames of {meta['size']}, not {n_frames} "
                         f"of {size}; nothing was kept (check free disk space and run again)")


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
    import webvtt

    timings = _cue_timing_lines(path)
    try:
        captions = webvtt.read(str(path))
    except Exception as error:  # webvtt raises several types for malformed files
        raise DatasetError(f"{path}: not a readable WebVTT file ({error}); regenerate or re-ingest it") from error
    if len(captions) != len(timings):  # webvtt-py drops a cue it cannot read without a word
        raise DatasetError(f"{path}: {len(timings)} cue timing lines but {len(captions)} cues could be read; "
                           "check each cue's text and blank lines, or regenerate / re-ingest it")
    # webvtt-py's *_in_seconds properties round to whole seconds; parse the stamps ourselves.
    return [Cue(parse_timestamp(c.start), parse_timestamp(c.end), " ".join(c.text.split())) for c in captions]


_STAMP = r"(?:\d+:)?[0-5]\d:[0-5]\d[.,]\d{3}"
_TIMING = re.compile(rf"^\s*({_STAMP})\s+-->\s+({_STAMP})(?:\s+.*)?$")


def _cue_timing_lines(path: str | os.PathLike) -> list[int]:
    """Line numbers of the cue timing lines of a WebVTT file; a malformed one raises `DatasetError`."""
    try:
        text = Path(path).read_text(encoding="utf-8-sig")
    except UnicodeDecodeError as error:
        raise DatasetError(f"{path}: not UTF-8 text ({error.reason}); re-save it as UTF-8") from error
    numbers = []
    for number, line in enumerate(text.splitlines(), start=1):
        if "-->" not in line:
            continue
        if not _TIMING.match(line):
            raise DatasetError(f"{path}:{number}: malformed cue timing {line.strip()!r}; write it as "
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


def read_video_frames(path: str | os.PathLike, fps: float | None = None) -> Iterator:
    """Decode an mp4 into (H, W, 3) uint8 arrays, one by one; with `fps`, refuse a video of another rate."""
    import imageio_ffmpeg
    import numpy as np

    reader = imageio_ffmpeg.read_frames(str(path), pix_fmt="rgb24")
    try:
        meta = next(reader)
    except (RuntimeError, StopIteration, OSError) as error:
        raise DatasetError(f"{path}: the video cannot be decoded ({_last_line(error)}); regenerate or re-ingest it"
                           ) from error
    width, height = meta["size"]
    if fps is not None and meta.get("fps") and abs(float(meta["fps"]) - fps) > 0.01 * fps:
        reader.close()
        raise DatasetError(f"{path} plays at {meta['fps']:g} fps but the dataset says {fps:g} fps; "
                           "regenerate or re-ingest it")
    try:
        for raw in reader:
            yield np.frombuffer(raw, dtype=np.uint8).reshape(height, width, 3)
    except RuntimeError as error:
        raise DatasetError(f"{path}: the video is corrupt ({_last_line(error)}); regenerate or re-ingest it") from error
    finally:
        reader.close()


def _last_line(error: BaseException) -> str:
    """The last non-empty line of an error's message (ffmpeg's own output comes before its verdict)."""
    lines = [line.strip() for line in str(error).splitlines() if line.strip()]
    return lines[-1] if lines else type(error).__name__


class NVDDataset:
    """A narrated-demonstration dataset folder, checked on opening.

    Args:
        path: the dataset folder (as written by `narrated generate` or `narrated ingest`).

    Raises:
        DatasetError: with a message that says what is wrong and what to do.
    """

    def __init__(self, path: str | os.PathLike) -> None:
        self.root = Path(path)
        info_path = self.root / "meta" / "info.json"
        if not self.root.is_dir():
            raise DatasetError(f"{self.root}: no such dataset folder; create one with `narrated generate`")
        if not info_path.is_file():
            raise DatasetError(
                f"{info_path} is missing: {self.root} is not a complete dataset; "
                "re-run `narrated generate` (it resumes) or `narrated ingest`"
            )
        try:
            self.info: dict[str, Any] = json.loads(info_path.read_text(encoding="utf-8"))
        except (json.JSONDecodeError, UnicodeDecodeError) as error:
            raise DatasetError(f"{info_path} is not valid JSON ({error}); regenerate the dataset") from error
        version = self.info.get("format_version")
        if version not in READABLE_VERSIONS:
            raise DatasetError(
                f"{self.root} has dataset format version {version!r}, but this narrated reads versions "
                f"{', '.join(map(str, READABLE_VERSIONS))}; regenerate it with this version's `narrated generate`, "
                "or install the narrated release that wrote it"
            )
        self._check_info(info_path)
        self.episodes: list[dict[str, Any]] = self._read_episodes()
        self._frames = None

    def _check_info(self, info_path: Path) -> None:
        fps, size = self.info.get("fps"), self.info.get("image_size")
        if isinstance(fps, bool) or not isinstance(fps, int | float) or not (math.isfinite(fps) and fps > 0):
            raise DatasetError(f"{info_path}: 'fps' is {fps!r}, not a positive number; regenerate the dataset")
        if size is not None and not (isinstance(size, list) and len(size) == 2
                                     and all(isinstance(v, int) and not isinstance(v, bool) and v > 0 for v in size)):
            raise DatasetError(f"{info_path}: 'image_size' is {size!r}, not [width, height]; regenerate the dataset")

    def _read_episodes(self) -> list[dict[str, Any]]:
        path = self.root / "meta" / "episodes.jsonl"
        if not path.is_file():
            raise DatasetError(f"{path} is missing; re-run `narrated generate` (it resumes)")
        episodes = []
        for number, line in enumerate(path.read_text(encoding="utf-8").splitlines(), start=1):
            if not line.strip():
                continue
            try:
                episode = json.loads(line)
            except json.JSONDecodeError as error:
                raise DatasetError(f"{path}:{number} is not valid JSON ({error}); regenerate the dataset") from error
            episodes.append(_checked_episode(episode, f"{path}:{number}"))
        counts = Counter(e["video_id"] for e in episodes)
        repeated = sorted(i for i, n in counts.items() if n > 1)
        if repeated:
            raise DatasetError(f"{path}: video id(s) {', '.join(repeated)} listed more than once; "
                               "regenerate the dataset")
        return episodes

    @property
    def video_ids(self) -> list[str]:
        """Ids of the videos, in order."""
        return [episode["video_id"] for episode in self.episodes]

    @property
    def fps(self) -> float:
        return float(self.info["fps"])

    def _member(self, *parts: str) -> Path:
        """The dataset file at `parts`, checked to exist and (symlinks followed) to lie inside the dataset."""
        path = self.root.joinpath(*parts)
        if not path.is_file():
            raise DatasetError(f"{path} is missing; re-run `narrated generate` (it resumes) or re-ingest the video")
        try:
            inside(self.root, path, "dataset file")
        except PathError as error:
            raise DatasetError(str(error)) from None
        return path

    def episode(self, video_id: str) -> dict[str, Any]:
        for episode in self.episodes:
            if episode["video_id"] == video_id:
                return episode
        raise KeyError(f"no video {video_id!r} in {self.root}; it has {', '.join(self.video_ids)}")

    def video_path(self, video_id: str) -> Path:
        return self._member("videos", f"{plain_name(video_id, 'video id')}.mp4")

    def duration(self, video_id: str) -> float | None:
        """The video's length in seconds, from its episode record (None if the record has no frame count)."""
        n_frames = self.episode(video_id).get("n_frames")
        return None if n_frames is None else n_frames / self.fps

    def narration(self, video_id: str) -> list[Cue]:
        """The narration cues of one video, checked: in order, non-overlapping, inside the video.

        Raises:
            DatasetError: a cue that cannot be read or does not fit the video (with its number).
        """
        from narrated.demos.transcripts import validate_cues

        path = self._member("narration", f"{plain_name(video_id, 'video id')}.vtt")
        return validate_cues(read_vtt(path), duration=self.duration(video_id), source=str(path))

    def frames(self):
        """The frame table (pyarrow Table) of the whole dataset."""
        if self._frames is None:
            import pyarrow.parquet as pq

            path = self._member("frames.parquet")
            try:
                table = pq.read_table(path)
            except Exception as error:  # pyarrow raises ArrowInvalid/OSError for truncated files
                raise DatasetError(
                    f"{path} is truncated or corrupt ({error}); delete it and re-run `narrated generate`"
                ) from error
            missing = [c for c in ("video_id", "frame_index", "boxes") if c not in table.column_names]
            if missing:
                raise DatasetError(f"{path} has no {', '.join(missing)} column(s); regenerate or re-ingest the dataset")
            self._frames = table
        return self._frames

    def video_frames(self, video_id: str):
        """The frame table rows of one video, as a pyarrow Table."""
        import pyarrow.compute as pc

        table = self.frames()
        rows = table.filter(pc.equal(table["video_id"], video_id))
        indices = rows["frame_index"].to_pylist()
        expected = self.episode(video_id).get("n_frames", len(indices))
        if indices != list(range(expected)):
            gaps = "" if len(indices) == expected else f"{len(indices)} rows for {expected} frames"
            raise DatasetError(f"{self.root / 'frames.parquet'}: the rows of {video_id} are not frames "
                               f"0..{expected - 1} in order ({gaps or 'indices out of order or repeated'}); "
                               "regenerate or re-ingest it")
        return rows

    def read_frames(self, video_id: str) -> Iterator:
        """Decode one video's frames, as (H, W, 3) uint8 arrays, checked against the dataset's metadata.

        Raises:
            DatasetError: (while iterating) a frame of another size than ``info.json``'s, another frame
                rate, or more or fewer frames than the episode record says.
        """
        size, path = self.info.get("image_size"), self.video_path(video_id)
        return _checked_frames(read_video_frames(path, fps=self.fps), path, self.episode(video_id).get("n_frames"),
                               tuple(size) if size else None)

    def __len__(self) -> int:
        return len(self.episodes)

    def __repr__(self) -> str:
        return f"NVDDataset({str(self.root)!r}, videos={len(self)})"


def _checked_episode(episode: Any, where: str) -> dict[str, Any]:
    """An episode record with a plain ``video_id`` and, if present, a positive integer ``n_frames``."""
    if not isinstance(episode, dict) or "video_id" not in episode:
        raise DatasetError(f"{where}: an episode record needs a 'video_id'; regenerate the dataset")
    try:
        plain_name(episode["video_id"], "video id")
    except PathError as error:
        raise DatasetError(f"{where}: {error}; the dataset may have been tampered with") from None
    n_frames = episode.get("n_frames")
    if n_frames is not None and (isinstance(n_frames, bool) or not isinstance(n_frames, int) or n_frames < 1):
        raise DatasetError(f"{where}: 'n_frames' is {n_frames!r}, not a positive integer; regenerate the dataset")
    return episode


def _checked_frames(frames: Iterator, path: Path, expected: int | None, size: tuple[int, int] | None) -> Iterator:
    """`frames`, refusing (as it goes) a frame of another (width, height) or a count other than `expected`."""
    count = 0
    for frame in frames:
        count += 1
        if size is not None and (frame.shape[1], frame.shape[0]) != size:
            raise DatasetError(f"{path}: frames are {frame.shape[1]}x{frame.shape[0]} but the dataset's info.json says "
                               f"{size[0]}x{size[1]}; regenerate or re-ingest the video")
        if expected is not None and count > expected:
            raise DatasetError(f"{path} has more frames than the {expected} its episode record says; "
                               "regenerate or re-ingest it")
        yield frame
    if expected is not None and count != expected:
        raise DatasetError(f"{path} has {count} frames but its episode record says {expected} (truncated?); "
                           "regenerate or re-ingest it")
