"""Fill the ``boxes`` of an ingested video's frames with an open-vocabulary detector.

Only the frames the reward needs are run through the detector: the first and last `k` frames of each
demonstration whose utterance parses (its negatives and positives), plus every `stride`-th frame
inside it (for the score-over-time figure). The queries of a video are the subject and object phrases
of all its parsed utterances, so every detected frame holds every object the narration names. Other
frames keep an empty ``boxes`` list.

Boxes are stored as in simulated datasets (``object_id`` null, ``label`` the queried phrase, pixel
``x1, y1, x2, y2``) plus the detector's ``score``; ``meta/info.json`` records the detector under
``"detector"`` (name, model, revision, transformers version, threshold, stride, k), which
`matcher_for_dataset` reads back so that training accepts exactly the detections the threshold kept.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from narrated.config.detect import DEFAULT_STRIDE
from narrated.detect.base import Detection
from narrated.detect.matching import PhraseMatcher, match_goal
from narrated.detect.owl import DetectorError


def detected_box_type():
    """The pyarrow type of a detected box: the dataset's box struct plus the detector's ``score``."""
    import pyarrow as pa

    from narrated.demos.format import box_struct_type

    return pa.struct([*box_struct_type(), pa.field("score", pa.float32())])


def matcher_for_dataset(info: dict[str, Any]) -> PhraseMatcher:
    """The phrase matcher for a dataset: minimum score = its detector's threshold (0.5 without one)."""
    detector = info.get("detector") or {}
    return PhraseMatcher(min_score=float(detector.get("threshold", 0.5)))


@dataclass
class Demonstration:
    """One parsed demonstration of a video and which of its frames are detected."""

    utterance: str
    subject: str
    object: str
    negatives: tuple[int, ...]
    positives: tuple[int, ...]
    frames: list[int]


@dataclass
class VideoDetections:
    """What detecting one video found.

    Attributes:
        video_id: the video.
        boxes: {frame index: detections} for the detected frames.
        demonstrations: the parsed demonstrations.
        missing: one line per demonstration whose first or last frames lack its subject or object.
    """

    video_id: str
    boxes: dict[int, list[Detection]] = field(default_factory=dict)
    demonstrations: list[Demonstration] = field(default_factory=list)
    missing: list[str] = field(default_factory=list)


def demonstrations(cues, n_frames: int, fps: float, k: int, stride: int) -> list[Demonstration]:
    """The demonstrations of a narration whose utterance parses, with the frames to detect in each."""
    from narrated.demos.segment import segment
    from narrated.language import ParseError, parse_goal

    found = []
    for seg in segment(cues, n_frames, fps, k):
        try:
            goal = parse_goal(seg.utterance)
        except ParseError:
            continue
        frames = set(seg.negative_frames) | set(seg.positive_frames) | set(range(seg.start_frame, seg.end_frame,
                                                                                  max(stride, 1)))
        found.append(Demonstration(seg.utterance, goal.subject, goal.object, tuple(seg.negative_frames),
                                   tuple(seg.positive_frames), sorted(frames)))
    return found


def _batches(frames: Iterator, wanted: set[int], size: int) -> Iterator[tuple[list[int], list]]:
    indices, images = [], []
    for index, frame in enumerate(frames):
        if index in wanted:
            indices.append(index)
            images.append(frame)
            if len(images) == size:
                yield indices, images
                indices, images = [], []
    if images:
        yield indices, images


def detect_video(dataset, video_id: str, detector, k: int = 3, stride: int = DEFAULT_STRIDE,
                 progress=None) -> VideoDetections:
    """Run `detector` on the frames of one video that the reward needs.

    Raises:
        DetectorError: the video has no decodable frames, or no parsed demonstration.
    """
    n_frames = dataset.video_frames(video_id).num_rows
    demos = demonstrations(dataset.narration(video_id), n_frames, dataset.fps, k, stride)
    if not demos:
        raise DetectorError(f"{video_id}: no utterance of the narration parses into a goal, so there is nothing "
                            "to detect; check the transcript (see docs/language.md for the sentence forms)")
    queries = list(dict.fromkeys(p for d in demos for p in (d.subject, d.object)))
    wanted = {f for d in demos for f in d.frames}
    result = VideoDetections(video_id)
    decoded = 0
    for indices, images in _batches(dataset.read_frames(video_id), wanted, detector.batch_size):
        decoded += len(indices)
        for index, found in zip(indices, detector.detect_batch(images, queries), strict=True):
            result.boxes[index] = found
        if progress is not None:
            progress(len(indices))
    if decoded == 0:
        raise DetectorError(f"{dataset.video_path(video_id)}: no video frames could be decoded; re-ingest a video "
                            "with a video stream")
    result.demonstrations = demos
    matcher = PhraseMatcher(min_score=detector.threshold, use_embeddings=False)
    for number, demo in enumerate(demos, start=1):
        for name, frames in (("first", demo.negatives), ("last", demo.positives)):
            if not any(match_goal(demo.subject, demo.object, result.boxes.get(f, []), matcher) for f in frames):
                result.missing.append(f"{video_id} demonstration {number} ({demo.utterance!r}): its subject "
                                      f"{demo.subject!r} or object {demo.object!r} is not detected above "
                                      f"{detector.threshold:g} in its {name} frames; finetune skips it")
                break
    return result


def box_rows(detections: list[Detection]) -> list[dict[str, Any]]:
    """Detections as the rows of a frame's ``boxes`` list."""
    return [{"object_id": None, "label": d.label, "x1": d.box[0], "y1": d.box[1], "x2": d.box[2], "y2": d.box[3],
             "score": d.score} for d in detections]


def write_boxes(root: Path, dataset, results: list[VideoDetections]) -> None:
    """Replace the ``boxes`` column of the detected videos' frame tables (and of frames.parquet)."""
    import pyarrow as pa

    from narrated.demos.format import write_table

    kind = pa.list_(detected_box_type())
    tables = {}
    for video_id in dataset.video_ids:
        table = dataset.video_frames(video_id)
        for result in results:
            if result.video_id == video_id:
                column = pa.array([box_rows(result.boxes.get(int(i), [])) for i in table["frame_index"].to_pylist()],
                                  kind)
                table = table.set_column(table.schema.get_field_index("boxes"), "boxes", column)
                write_table(root / "frames" / f"{video_id}.parquet", table)
        tables[video_id] = table
    unified = [t.cast(pa.schema([f if f.name != "boxes" else pa.field("boxes", kind) for f in t.schema]))
               for t in tables.values()]
    write_table(root / "frames.parquet", pa.concat_tables(unified))


def detect_dataset(root: str | Path, detector, k: int = 3, stride: int = DEFAULT_STRIDE,
                   video_ids: list[str] | None = None, progress=None) -> dict[str, Any]:
    """Detect the objects of an ingested dataset's videos and write them into its frame tables.

    Args:
        root: the dataset folder (written by `narrated ingest`).
        detector: an open-vocabulary detector (`narrated.detect.owl.OWLv2Detector`).
        k: negatives/positives per demonstration (as `narrated finetune --k`).
        stride: also detect every `stride`-th frame of each demonstration.
        video_ids: the videos to detect (default: all).
        progress: called with the number of frames after each batch.

    Returns:
        A summary: ``frames`` detected, ``demos``, ``missing`` (lines), ``detector`` (its description).

    Raises:
        DetectorError: a video without frames or parsed demonstrations, or no demonstration of any
            video with its subject and object detected.
    """
    from narrated.demos.dataset import NVDDataset
    from narrated.demos.format import write_info

    root = Path(root)
    dataset = NVDDataset(root)
    if dataset.info.get("has_ground_truth"):
        raise DetectorError(f"{root}: a simulated dataset (its boxes come from the simulator); `narrated detect` "
                            "fills the boxes of videos written by `narrated ingest`")
    if stride < 1 or k < 1:
        raise DetectorError(f"--stride and --k must be at least 1 (got stride {stride}, k {k})")
    results = [detect_video(dataset, vid, detector, k, stride, progress) for vid in video_ids or dataset.video_ids]
    demos = sum(len(r.demonstrations) for r in results)
    missing = [line for r in results for line in r.missing]
    if demos and len(missing) == demos:
        raise DetectorError(f"{root}: no demonstration has its subject and object detected above "
                            f"{detector.threshold:g} in both its first and last frames; lower --detector-threshold, "
                            "or check that the narration names what the video shows")
    write_boxes(root, dataset, results)
    description = {**detector.describe(), "k": k, "stride": stride,
                   "frames_detected": sum(len(r.boxes) for r in results),
                   "queries": "subject and object phrases of each video's utterances, with catalogue synonyms"}
    write_info(root, {**{key: v for key, v in dataset.info.items() if key != "format_version"},
                      "detector": description})
    return {"frames": description["frames_detected"], "demos": demos, "missing": missing, "detector": description}
