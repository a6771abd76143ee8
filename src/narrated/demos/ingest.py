"""`narrated ingest`: bring a real narrated video into the dataset format of `narrated generate`.

The output folder holds one video (see `narrated.demos.format`): ``videos/<id>.mp4`` (an .mp4 input is
copied as it is; anything else FFmpeg decodes is re-encoded to H.264, its audio kept), the narration as
``narration/<id>.vtt`` (from ``--transcript FILE``, or recognised with ``--asr``), and the frame table
``frames/<id>.parquet`` / ``frames.parquet`` with ``video_id``, ``frame_index``, ``time`` and ``boxes``.
There are no ``gt_`` columns (a real video has no simulator ground truth), and ``boxes`` is an empty
list on every frame: no detector for real video exists yet, so boxes are filled in by a later stage.

The episode record (``meta/episodes.jsonl``) also lists the demonstrations the narration segments the
video into (`narrated.demos.segment`) with the goal the parser reads from each utterance, or why it
could not; utterances that do not parse are kept in the narration and counted, not dropped silently.

Everything is written into a temporary folder beside ``--out`` and renamed into place at the end, so
on any error nothing half-written is left under ``--out``.
"""

from __future__ import annotations

import json
import re
import shutil
import subprocess
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import imageio_ffmpeg
import pyarrow as pa

from narrated import __version__
from narrated.atomic import write_json
from narrated.config.ingest import Config
from narrated.demos.asr import ASRError, transcribe_heard
from narrated.demos.asr_goals import judge_or_recover, object_names, split_narrations
from narrated.demos.dataset import NVDDataset
from narrated.demos.format import Cue, DatasetError, box_struct_type, write_info, write_table, write_vtt
from narrated.demos.lerobot_ingest import ingest_lerobot
from narrated.demos.segment import segment
from narrated.demos.transcripts import extend_cues, read_transcript, validate_cues
from narrated.demos.video_io import read_video_frames, write_video
from narrated.detect.command import summary_line
from narrated.detect.owl import build_detector
from narrated.detect.video import detect_dataset
from narrated.errors import plain_name
from narrated.folders import check_out, staged_folder
from narrated.language import ParseError, demonstration_goals
from narrated.progressbar import PlainProgress, interactive


class IngestError(DatasetError):
    """The video, the transcript or the options cannot make a dataset; the message says what to fix."""


@dataclass(frozen=True)
class VideoInfo:
    """What the ingester needs to know about a video file."""

    n_frames: int
    fps: float
    width: int
    height: int
    has_audio: bool

    @property
    def duration(self) -> float:
        return self.n_frames / self.fps


def run(config: Config) -> None:
    """Ingest and print a summary; on bad input, exit with a one-line error."""
    try:
        if interactive():
            summary = ingest(config)
        else:  # a log: a line every 30 s through speech recognition and detection, which report nothing
            with PlainProgress(desc=f"ingest {config.video}") as lines:
                summary = ingest(config)
                lines.note = f"{summary['n_frames']} frames"
    except DatasetError as error:
        raise SystemExit(f"narrated ingest: error: {error}") from None
    print(
        f"wrote {summary['out']}: {summary['n_frames']} frames at {summary['fps']:g} fps, "
        f"{summary['cues']} utterances, {summary['demos']} demonstrations, "
        f"{summary['parsed']} parsed into goals, {summary['unparsed']} skipped (unparseable)"
        + (f", {len(summary['dropped'])} recognised utterances dropped as uncertain" if config.asr else "")
    )
    if summary.get("detection"):
        print(summary_line(summary["detection"]))


def ingest(config: Config) -> dict[str, Any]:
    """Write the dataset folder of one narrated video.

    Args:
        config: what to ingest and where.

    Returns:
        A summary: ``out``, ``video_id``, ``n_frames``, ``fps``, ``cues``, ``demos``, ``parsed``, ``unparsed``.

    Raises:
        IngestError: bad options, a missing or undecodable video, an existing --out.
        narrated.demos.transcripts.TranscriptError: the transcript is unreadable or does not fit the video.
        narrated.demos.asr.ASRError: speech recognition cannot run (no audio, no model, ...).
    """
    if Path(config.video).is_dir():  # a LeRobot v3.0 dataset folder: the tasks of its episodes are the narration

        return ingest_lerobot(config)
    if config.asr == (config.transcript is not None):
        raise IngestError("give either --transcript FILE or --asr (exactly one of them)")
    video, out = Path(config.video), Path(config.out)
    check_out(out, config.overwrite, IngestError)
    info = probe_video(video)
    detector = _build_detector(config)  # before recognition: missing weights fail fast
    dropped: list[dict[str, Any]] = []
    cues = narration_cues(config, video, info, dropped)
    vid = plain_name(config.video_id or re.sub(r"[^A-Za-z0-9_.-]+", "_", video.stem), "--video-id")
    with staged_folder(out, config.overwrite, "ingest", IngestError) as staging:
        record = _write_dataset(staging, config, video, vid, info, cues)
        detection = None
        if detector is not None:
            detection = detect_dataset(staging, detector, k=config.k, stride=config.detect_stride)

        NVDDataset(staging)  # the folder must open before it takes the real name
    demos = record["narration_segments"]
    parsed = sum(d["goal"] is not None for d in demos)
    return {
        "out": out,
        "video_id": vid,
        "n_frames": info.n_frames,
        "fps": info.fps,
        "cues": len(cues),
        "demos": len(demos),
        "parsed": parsed,
        "unparsed": len(demos) - parsed,
        "detection": detection,
        "dropped": dropped,
    }


def _build_detector(config: Config):
    if config.detector is None:
        return None

    return build_detector(config.detector, config.detector_threshold)


def probe_video(path: Path) -> VideoInfo:
    """Frame count, rate, size and whether there is audio, by decoding the video once.

    Raises:
        IngestError: the file is missing, cannot be decoded, or has no video frames.
    """
    if not path.is_file():
        broken = " (a symbolic link that leads nowhere: dangling, or a loop)" if path.is_symlink() else ""
        raise IngestError(f"{path}: no such video file{broken}")
    try:
        reader = imageio_ffmpeg.read_frames(str(path))
        meta = next(reader)
        reader.close()
        n_frames, _ = imageio_ffmpeg.count_frames_and_secs(str(path))
    except (RuntimeError, StopIteration, OSError, KeyError) as error:
        detail = str(error).strip().splitlines()[-1] if str(error).strip() else type(error).__name__
        raise IngestError(
            f"{path}: the video cannot be decoded ({detail}); convert it to an H.264 mp4, e.g. with "
            "ffmpeg -i INPUT -c:v libx264 -c:a aac OUTPUT.mp4"
        ) from error
    fps = float(meta.get("fps") or 0)
    if n_frames < 1 or fps <= 0:
        raise IngestError(f"{path}: no video frames could be decoded; give a file with a video stream")
    width, height = meta["size"]
    return VideoInfo(int(n_frames), fps, int(width), int(height), bool(meta.get("audio_codec")))


def narration_cues(config: Config, video: Path, info: VideoInfo, dropped: list | None = None) -> list[Cue]:
    """The checked (and, with `Config.extend`, stretched) cues of the narration.

    With --asr and `Config.asr_goals`, two narrations recognised as one utterance are cut in two
    (`split_narrations`), recognised utterances are corrected against the lexicon, one whose goal is uncertain
    is read again from its audio (`recover`), and those still uncertain are removed after stretching (their
    frames then belong to no demonstration); each is appended to `dropped` as {start, heard, reason}.
    """
    if config.transcript is not None:
        cues = read_transcript(config.transcript, duration=info.duration, pause=config.pause)
    else:
        if not info.has_audio:
            raise ASRError(f"{video}: has no audio track to recognise; pass --transcript FILE instead of --asr")
        prompt = config.asr_prompt
        if config.asr_goals and config.objects:  # a long list (the whole catalogue) derails tiny.en's timing

            prompt = f"{prompt} Objects: {', '.join(object_names(config.objects))}.".strip()
        heard = transcribe_heard(video, model=config.model, pause=config.pause, initial_prompt=prompt)
        heard = split_narrations(heard) if config.asr_goals else heard  # two narrations run together: two cues
        # The audio track may run a little past the last frame; speech there narrates nothing visible.
        # A one-word utterance may come back with its end stamped before its start: give it 50 ms.
        scored = [(Cue(c.start, min(max(c.end, c.start + 0.05), info.duration), c.text), [w.probability for w in ws])
                  for c, ws in heard if c.start < info.duration - 1e-3]
        if not scored:
            raise ASRError(f"{video}: no speech was recognised; check the audio track, or pass --transcript FILE")
        cues = validate_cues([c for c, _ in scored], duration=info.duration, source=f"{video} (speech recognition)")
    cues = extend_cues(cues, info.duration) if config.extend else cues
    if config.asr and config.asr_goals:
        cues = _keep_certain_goals(config, video, cues, scored, dropped)
    return cues


def _keep_certain_goals(config: Config, video: Path, cues: list[Cue], scored: list, dropped) -> list[Cue]:
    """The utterances whose goal is certain, read again (`recover`) before an uncertain one is dropped."""
    kept = []
    for cue, (words, heard) in zip(cues, scored, strict=True):
        verdict = judge_or_recover(video, words, cue.text, heard, config.objects or None, config.min_probability,
                                   config.model)
        if verdict.goal is not None:
            kept.append(Cue(cue.start, cue.end, verdict.text))
        elif dropped is not None:
            dropped.append({"start": cue.start, "heard": cue.text, "reason": verdict.reason})
    if not kept:
        raise ASRError(f"{video}: none of the {len(cues)} recognised utterances names a certain goal (first: "
                       f"{cues[0].text!r}); pass --transcript FILE, name the scene's objects with --objects, "
                       "or keep every utterance with --no-asr-goals")
    return kept


def _write_dataset(root: Path, config: Config, video: Path, vid: str, info: VideoInfo, cues: list[Cue]) -> dict:
    _write_video(video, root / "videos" / f"{vid}.mp4", info)
    write_vtt(root / "narration" / f"{vid}.vtt", cues)
    table = frame_table(vid, info)
    write_table(root / "frames" / f"{vid}.parquet", table)
    write_table(root / "frames.parquet", table)
    record = {
        "video_id": vid,
        "seed": None,
        "n_frames": info.n_frames,
        "fps": info.fps,
        "objects": [],
        "source": video.name,
        "narration_segments": narration_segments(cues, info, config.k),
    }
    write_json(root / "meta" / "episodes" / f"{vid}.json", record)
    (root / "meta" / "episodes.jsonl").write_text(json.dumps(record, sort_keys=True) + "\n", encoding="utf-8")
    write_info(root, _info(config, video, info))
    return record


def _write_video(source: Path, target: Path, info: VideoInfo) -> None:
    if source.suffix.lower() == ".mp4":
        target.parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(source, target)
        return

    with tempfile.TemporaryDirectory() as scratch:
        audio = None
        if info.has_audio:
            audio = Path(scratch) / "audio.wav"
            command = [imageio_ffmpeg.get_ffmpeg_exe(), "-v", "error", "-i", str(source), "-vn", str(audio)]
            if subprocess.run(command, capture_output=True).returncode != 0:
                audio = None
        write_video(target, read_video_frames(source), info.fps, audio_path=audio)


def frame_table(vid: str, info: VideoInfo):
    """The frame table of an ingested video: no ground truth, and no boxes until a detector fills them."""
    n = info.n_frames
    return pa.table(
        {
            "video_id": pa.array([vid] * n, pa.string()),
            "frame_index": pa.array(range(n), pa.int32()),
            "time": pa.array([i / info.fps for i in range(n)], pa.float32()),
            "boxes": pa.array([[] for _ in range(n)], pa.list_(box_struct_type())),
        }
    )


def narration_segments(cues: list[Cue], info: VideoInfo, k: int) -> list[dict[str, Any]]:
    """The demonstrations of the narration, each with its parsed goal or the reason it has none.

    An utterance with several goals (`narrated.language.demonstration_goals`) gives one demonstration per
    goal over the same frames, each with ``goal_of: [i, n]``; one the parser is unsure of, or that gives one
    object two places, gives one demonstration without a goal and the reason in ``parse_error``.
    """
    segments = []
    for demo in segment(cues, info.n_frames, info.fps, k=k):
        entry: dict[str, Any] = {
            "utterance": demo.utterance,
            "start_frame": demo.start_frame,
            "end_frame": demo.end_frame,
            "negative_frames": list(demo.negative_frames),
            "positive_frames": list(demo.positive_frames),
            "goal": None,
        }
        try:
            goals = demonstration_goals(demo.utterance)
        except ParseError as error:  # unsure, or one object given two places: a guess would mislabel frames
            entry["parse_error"] = error.reason
            segments.append(entry)
            continue
        for number, parsed in enumerate(goals):
            goal = parsed.goal
            labelled = {
                **entry,
                "goal": {"subject": goal.subject, "relation": goal.relation, "object": goal.object},
                "parse_confidence": parsed.confidence,
            }
            if len(goals) > 1:
                labelled["goal_of"] = [number + 1, len(goals)]
            segments.append(labelled)
    return segments


def _info(config: Config, video: Path, info: VideoInfo) -> dict[str, Any]:
    narration: dict[str, Any] = {"transcript": config.transcript.name} if config.transcript else {}
    if config.asr:
        narration = {"asr_model": config.model, "asr_prompt": config.asr_prompt, "pause": config.pause}
    return {
        "generator": "narrated ingest",
        "narrated_version": __version__,
        "fps": info.fps,
        "image_size": [info.width, info.height],
        "camera": None,
        "source": {"video": video.name, **narration, "extend": config.extend},
        "seed": None,
        "split": "real",
        "has_audio": info.has_audio,
        "has_ground_truth": False,
    }
