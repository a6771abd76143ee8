"""`narrated score-frames`: the reward detector's per-frame score, decision and progress over every episode of a
dataset (a narrated dataset or a LeRobot v3.0 folder).

``OUT/frame_rewards.parquet`` (every frame: score, threshold, margin, decision, progress, the matched boxes),
``OUT/narrated_progress.parquet`` (the progress in the layout of LeRobot's reward models, when the checkpoint
has a progress head), and with ``--plots`` / ``--rerun`` one PNG / one ``.rrd`` per episode. Boxes are the
dataset's (the simulator's, or an open-vocabulary detector's for ingested footage), or with ``--detector``
detected here on every frame. The folder is built beside ``--out`` and renamed into place at the end, so a
failed run leaves nothing. docs/reward.md has the layout and the columns.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path

from narrated.config.score_frames import Config
from narrated.demos.format import write_table
from narrated.detect import PhraseMatcher
from narrated.detect.open_vocab import build_detector
from narrated.errors import PathError, check_fields
from narrated.folders import check_out, staged_folder
from narrated.language import ParseError
from narrated.progressbar import bar
from narrated.reward.detector import RewardDetector
from narrated.reward.frames.episodes import Episode, Episodes, VideoFrames, open_episodes
from narrated.reward.frames.score import PROGRESS_NAME, TABLE_NAME, frame_table, progress_table, score_episode
from narrated.reward.frames.views import EpisodePlots, EpisodeRecording
from narrated.staging import fetch

__all__ = ["Config", "Summary", "run", "score_frames"]

PLOTS, RECORDINGS = "plots", "rerun"


@dataclass(frozen=True)
class Summary:
    """What `score_frames` wrote.

    Attributes:
        out: the output folder.
        kind: ``"nvd"`` or ``"lerobot"``, the kind of dataset scored.
        episodes: episodes scored.
        frames: frames scored (rows of frame_rewards.parquet).
        detected: frames whose subject and object were detected (rows with a score).
        unparsed: episodes whose task does not parse into a goal (no frame of theirs is scored).
        progress: whether the checkpoint has a progress head (otherwise progress is null and no
            narrated_progress.parquet is written).
        plots: PNGs drawn.
        recordings: ``.rrd`` files written.
    """

    out: Path
    kind: str
    episodes: int
    frames: int
    detected: int
    unparsed: int
    progress: bool
    plots: int
    recordings: int


def run(config: Config) -> None:
    """Score, write, print a summary; bad input exits with one line."""
    summary = score_frames(config)
    wrote = [TABLE_NAME] + ([PROGRESS_NAME] if summary.progress else [])
    wrote += [f"{PLOTS}/ ({summary.plots} PNG)"] if summary.plots else []
    wrote += [f"{RECORDINGS}/ ({summary.recordings} .rrd)"] if summary.recordings else []
    print(f"wrote {summary.out}: {', '.join(wrote)}; {summary.episodes} episodes of the {summary.kind} dataset, "
          f"{summary.frames} frames, {summary.detected} with the subject and object detected; {summary.unparsed} "
          "episodes whose task does not parse into a goal")
    if not summary.progress:
        print("note: the reward checkpoint has no progress head: progress is null and no "
              f"{PROGRESS_NAME} is written (train one with `narrated finetune`)")


def score_frames(config: Config, progress: bool = True) -> Summary:
    """Score every frame of `config.data` and write the outputs into `config.out`.

    Args:
        config: the command's settings.
        progress: show a progress bar over the episodes.

    Raises:
        narrated.demos.format.DatasetError: `data` is not a readable dataset, or has no episode.
        narrated.reward.checkpoint.CheckpointError: `checkpoint` is not a reward checkpoint.
        narrated.detect.owl.DetectorError: the --detector cannot be loaded.
        PathError: `out` holds files, or overlaps `data`.
    """
    check_fields(config)
    config.validate()
    config.check_paths()
    out = Path(config.out)
    _check_out(out)
    found = open_episodes(fetch(config.data))
    checkpoint = fetch(config.checkpoint, what="--checkpoint")
    reward = RewardDetector.load(checkpoint)
    detector = _detector(config)
    matcher = found.matcher if detector is None else PhraseMatcher(min_score=detector.threshold,
                                                                  use_embeddings=False)
    with staged_folder(out, False, "score-frames", PathError) as staging:
        plots = None
        if config.plots:
            (staging / PLOTS).mkdir()
            plots = EpisodePlots()
        if config.rerun:
            (staging / RECORDINGS).mkdir()
        frames = VideoFrames(found.fps) if (config.rerun or detector is not None) else None
        scores = []
        try:
            for episode in bar(found.episodes, desc="episodes", unit="episode", disable=not progress):
                scores.append(_episode(episode, found, reward, detector, matcher, frames, plots, staging, config))
        finally:
            if frames is not None:
                frames.close()
        table = frame_table(found.episodes, scores, found.fps)
        write_table(staging / TABLE_NAME, table)
        if reward.has_progress:
            write_table(staging / PROGRESS_NAME, progress_table(table, str(config.checkpoint or "narrated default")))
    detected = sum(int(s.detected.sum()) for s in scores)
    return Summary(out, found.kind, len(scores), table.num_rows, detected, sum(s.goal is None for s in scores),
                   reward.has_progress, len(scores) if config.plots else 0, len(scores) if config.rerun else 0)


def _check_out(out: Path) -> None:
    """Refuse an --out that is a file or holds files (the command never replaces or mixes into a folder)."""
    if out.is_dir() and any(out.iterdir()):
        raise PathError(f"--out {out} already holds files; choose another --out, or remove it first")
    check_out(out, False, PathError)


def _detector(config: Config):
    """The --detector, built (its weights loaded) before any output is written; None without one."""
    if config.detector is None:
        return None
    return build_detector(config.detector, config.detector_threshold, config.batch_size, config.device)


def _episode(episode: Episode, found: Episodes, reward: RewardDetector, detector, matcher: PhraseMatcher,
             frames: VideoFrames | None, plots: EpisodePlots | None, staging: Path, config: Config):
    """Score one episode (decoding its frames for the detector and the recording where asked) and draw it."""
    name = f"episode_{episode.episode_index:06d}"
    recording = (EpisodeRecording(staging / RECORDINGS / f"{name}.rrd", _application(found.root.name, name), found.fps)
                 if config.rerun else None)
    detections = episode.boxes
    if frames is not None:
        detections = _decoded(episode, frames, detector, reward, recording)
    scores = score_episode(reward, episode, detections, matcher, found.image_size)
    if recording is not None:
        recording.finish(episode, scores)
    if plots is not None:
        plots.draw(staging / PLOTS / f"{name}.png", episode, scores)
    return scores


def _application(dataset: str, episode: str) -> str:
    """A recording's application id, ``<dataset>_<episode>`` (LeRobot's viewer names its files so; rerun
    accepts only letters, digits, ``_`` and ``-`` in it)."""
    return re.sub(r"[^A-Za-z0-9_-]", "_", f"{dataset}_{episode}")


def _decoded(episode: Episode, frames: VideoFrames, detector, reward: RewardDetector,
             recording: EpisodeRecording | None):
    """Decode the episode's frames once: log each into the recording, and (with a detector) detect the goal's
    objects in them; the detections to score (the dataset's without a detector)."""
    try:
        goal = reward.parse(episode.task) if detector is not None else None
    except ParseError:
        goal = None
    found, batch = [], []
    for offset, rgb in enumerate(frames.of(episode)):
        if recording is not None:
            recording.frame(offset, rgb)
        if goal is not None:
            batch.append(rgb)
            if len(batch) == detector.batch_size:
                found += detector.detect_batch(batch, [goal.subject, goal.object])
                batch = []
    if batch:
        found += detector.detect_batch(batch, [goal.subject, goal.object])
    if detector is None:
        return episode.boxes
    return found if goal is not None else [() for _ in range(episode.length)]
