"""From timed utterances to demonstrations, as in the paper (Tung et al. 2018, section 3.2).

A video is cut into demonstrations wherever two consecutive utterances differ; repeats of one utterance
are merged into one demonstration. A frame is paired with the cue whose time span contains its timestamp
(``frame_index / fps``, start inclusive, end exclusive); frames under two cues at once are dropped, as
are frames under none. The first `k` frames of a demonstration are its negatives (the goal is not met
yet) and the last `k` its positives (the goal is met).
"""

from __future__ import annotations

from dataclasses import dataclass

from narrated.demos.format import Cue
from narrated.errors import check_arguments
from narrated.language.tokenize import tokenize


@dataclass(frozen=True)
class Segment:
    """One demonstration: the frames paired with one utterance.

    Attributes:
        utterance: the utterance (text of its first cue).
        start_frame: first frame paired with it.
        end_frame: one past the last frame paired with it.
        frames: every frame paired with it (and with no other cue), in order; frames in a gap between
            merged repeats, or under two cues, are missing.
        negative_frames: the first ``k`` of `frames`.
        positive_frames: the last ``k`` of `frames`.
        start: start time of its first cue, in seconds.
        end: end time of its last cue, in seconds.
    """

    utterance: str
    start_frame: int
    end_frame: int
    frames: tuple[int, ...]
    negative_frames: tuple[int, ...]
    positive_frames: tuple[int, ...]
    start: float
    end: float


def same_utterance(first: str, second: str) -> bool:
    """Whether two utterances are the same words (case and punctuation aside)."""
    return tokenize(first) == tokenize(second)


def segment(cues: list[Cue], n_frames: int, fps: float, k: int = 3) -> list[Segment]:
    """Cut a narrated video into demonstrations.

    Args:
        cues: the narration, in any order (sorted by start time here); cues may overlap.
        n_frames: number of frames of the video.
        fps: frames per second.
        k: negatives and positives per demonstration. A demonstration with fewer than ``2 * k`` frames
            gets ``len(frames) // 2`` of each, so negatives and positives never share a frame; one with a
            single frame gets none.

    Returns:
        The demonstrations in time order; utterances that end up with no frame are left out.

    Raises:
        narrated.errors.ConfigError: (a `ValueError`) `n_frames` negative or above its bound (refused before a
            list per frame is allocated), `fps` not positive, or `k` below 1, named as the argument.
    """
    check_arguments(n_frames=n_frames, fps=fps, k=k)
    ordered = sorted(cues, key=lambda cue: (cue.start, cue.end))
    owner = _frame_owners(ordered, n_frames, fps)
    groups: list[list[int]] = []  # indices into `ordered`, one list per demonstration
    for index, cue in enumerate(ordered):
        if groups and same_utterance(ordered[groups[-1][-1]].text, cue.text):
            groups[-1].append(index)
        else:
            groups.append([index])
    segments = []
    for group in groups:
        members = set(group)
        frames = tuple(frame for frame, cue in enumerate(owner) if cue in members)
        if not frames:
            continue
        each = min(k, len(frames) // 2)
        segments.append(
            Segment(
                utterance=ordered[group[0]].text,
                start_frame=frames[0],
                end_frame=frames[-1] + 1,
                frames=frames,
                negative_frames=frames[:each],
                positive_frames=frames[len(frames) - each :],
                start=ordered[group[0]].start,
                end=max(ordered[i].end for i in group),
            )
        )
    return segments


def _frame_owners(cues: list[Cue], n_frames: int, fps: float) -> list[int | None]:
    """For each frame, the index of the one cue that covers it, or None (no cue, or two)."""
    owner: list[int | None] = [None] * n_frames
    count = [0] * n_frames
    for index, cue in enumerate(cues):
        first = max(0, _first_frame_at_or_after(cue.start, fps))
        last = min(n_frames, _first_frame_at_or_after(cue.end, fps))
        for frame in range(first, last):
            count[frame] += 1
            owner[frame] = index
    return [cue if count[frame] == 1 else None for frame, cue in enumerate(owner)]


def _first_frame_at_or_after(seconds: float, fps: float) -> int:
    """Smallest frame index whose timestamp ``index / fps`` is at or after `seconds`."""
    index = int(seconds * fps)
    # Guard against float error: 0.3 * 10 is 2.9999999999999996.
    if index / fps < seconds - 1e-9:
        index += 1
    while index > 0 and (index - 1) / fps >= seconds - 1e-9:
        index -= 1
    return index
