"""`NVDDataset`: a narrated-demonstration dataset folder (`narrated.demos.format`), checked on opening and
as it is read."""

from __future__ import annotations

import json
import math
import os
from collections import Counter
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from narrated.demos.format import READABLE_VERSIONS, Cue, DatasetError, read_vtt
from narrated.demos.video_io import read_video_frames
from narrated.errors import PathError, inside, plain_name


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
            self.info: dict[str, Any] = json.loads(info_path.read_text(encoding="utf-8-sig"))
        except (json.JSONDecodeError, UnicodeDecodeError) as error:
            raise DatasetError(f"{info_path} is not valid JSON ({error}); regenerate the dataset") from error
        if not isinstance(self.info, dict):
            raise DatasetError(f"{info_path} holds {json.dumps(self.info)[:40]}, not a JSON object; "
                               "regenerate the dataset")
        version = self.info.get("format_version")
        if version is None and "codebase_version" in self.info:
            raise DatasetError(f"{self.root} is a LeRobot dataset, not a narrated one; give it to `narrated ingest "
                               f"{self.root} --out DIR` first (or pass the dataset it was exported from)")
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
        if fps > MAX_FPS:
            raise DatasetError(f"{info_path}: 'fps' is {fps!r}, not a video frame rate (at most {MAX_FPS}); "
                               "regenerate the dataset")
        if size is not None and not (isinstance(size, list) and len(size) == 2
                                     and all(isinstance(v, int) and not isinstance(v, bool) and v > 0 for v in size)):
            raise DatasetError(f"{info_path}: 'image_size' is {size!r}, not [width, height]; regenerate the dataset")

    def _read_episodes(self) -> list[dict[str, Any]]:
        path = self.root / "meta" / "episodes.jsonl"
        if not path.is_file():
            raise DatasetError(f"{path} is missing; re-run `narrated generate` (it resumes)")
        episodes = []
        for number, line in enumerate(path.read_text(encoding="utf-8-sig").splitlines(), start=1):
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
        if not episodes:
            raise DatasetError(f"{path} lists no videos: {self.root} is empty or incomplete; "
                               "re-run `narrated generate` (it resumes) or `narrated ingest`")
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
        known = ", ".join(self.video_ids[:5]) + (f" ... ({len(self.video_ids)} videos)" if len(self) > 5 else "")
        raise DatasetError(f"no video {video_id!r} in {self.root}; it has {known}")

    def video_path(self, video_id: str) -> Path:
        self.episode(video_id)  # an unknown id is named as one, not as a missing (or damaged) mp4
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

        self.episode(video_id)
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
            _check_frame_columns(table, path)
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
        size = self.info.get("image_size")
        _check_boxes(rows, self.root / "frames.parquet", video_id, tuple(size) if size else None)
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

    def check_frame_size(self, video_id: str) -> None:
        """Refuse a video whose frames are of another size than ``info.json``'s ``image_size``, by which its boxes
        are normalised (decodes one frame). Nothing to check without an ``image_size`` or an mp4."""
        path = self.root / "videos" / f"{plain_name(video_id, 'video id')}.mp4"
        if self.info.get("image_size") and path.is_file():
            frames = self.read_frames(video_id)
            next(frames, None)
            frames.close()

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


_BOX_FIELDS = ("label", "x1", "y1", "x2", "y2")
#: Highest frame rate a dataset may claim; pixels a box may reach past the image (as `narrated.reward.features`).
MAX_FPS, EDGE_TOLERANCE = 1000, 0.5


def _check_frame_columns(table, path: Path) -> None:
    """Refuse a frame table whose columns have other types than `narrated generate` / `ingest` write."""
    import pyarrow as pa

    video_id, frame_index, boxes = (table.schema.field(c).type for c in ("video_id", "frame_index", "boxes"))
    problems = []
    if not (pa.types.is_string(video_id) or pa.types.is_large_string(video_id)):
        problems.append(f"video_id is {video_id}, not string")
    if not pa.types.is_integer(frame_index) and not pa.types.is_floating(frame_index):
        problems.append(f"frame_index is {frame_index}, not an integer")
    if not (pa.types.is_list(boxes) or pa.types.is_large_list(boxes)) or not pa.types.is_struct(boxes.value_type) \
            or any(boxes.value_type.get_field_index(f) < 0 for f in _BOX_FIELDS):
        problems.append(f"boxes is {boxes}, not a list of {{{', '.join(_BOX_FIELDS)}}} structs")
    if problems:
        raise DatasetError(f"{path}: {'; '.join(problems)}; regenerate or re-ingest the dataset")


def _check_boxes(rows, path: Path, video_id: str, size: tuple[int, int] | None = None) -> None:
    """Refuse boxes of one video's rows with a NaN or infinite coordinate, or reversed (x2 < x1 or y2 < y1; a
    detector's box clipped to the image may have no area, and is refused only if a segment trains on it)."""
    import numpy as np
    import pyarrow.compute as pc

    boxes = pc.list_flatten(rows["boxes"])
    if len(boxes) == 0:
        return
    x1, y1, x2, y2 = (np.asarray(pc.struct_field(boxes, f).to_numpy(zero_copy_only=False), dtype=np.float64)
                      for f in ("x1", "y1", "x2", "y2"))
    finite = np.isfinite(x1) & np.isfinite(y1) & np.isfinite(x2) & np.isfinite(y2)
    reversed_ = (x2 < x1) | (y2 < y1)
    outside = np.zeros_like(finite) if size is None else (
        (np.minimum(x1, x2) < -EDGE_TOLERANCE) | (np.minimum(y1, y2) < -EDGE_TOLERANCE)
        | (np.maximum(x1, x2) > size[0] + EDGE_TOLERANCE) | (np.maximum(y1, y2) > size[1] + EDGE_TOLERANCE))
    bad = ~finite | reversed_ | outside
    if bad.any():
        index = int(np.argmax(bad))
        owner = np.repeat(np.asarray(rows["frame_index"].to_pylist()), pc.list_value_length(rows["boxes"])
                          .fill_null(0).to_numpy(zero_copy_only=False))
        box = (x1[index], y1[index], x2[index], y2[index])
        what = ("a NaN or infinite coordinate" if not finite[index] else
                "reversed corners (need x2 >= x1, y2 >= y1)" if reversed_[index] else
                f"corners outside the {size[0]}x{size[1]} image")
        raise DatasetError(f"{path}: {video_id} frame {owner[index]} has a box with {what} "
                           f"({', '.join(f'{v:g}' for v in box)}), {int(bad.sum())} such box(es) in all; "
                           "regenerate or re-ingest the video")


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
