"""Training pairs for the relation module: random negatives (static images) and hard negatives mined
from demonstrations: the first frames of a demonstration against its last, same sentence, same pair
of objects (the paper's); and the last frames of other demonstrations of the same pair whose narrated
relation excludes this one (`narrated_negative_pairs`).

Reading a demonstration dataset: narration cues -> segments (`narrated.demos.segment`) -> each
utterance parsed (`narrated.language.parse_goal`) -> its subject and object phrases matched to the
boxes of each of the segment's first k and last k frames (`narrated.detect.PhraseMatcher`). Frames
where either is not detected are dropped, and segments left without a positive or a negative frame,
or whose utterance does not parse, are skipped. Ground-truth (``gt_*``) columns are never read.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from narrated.reward.scenes import BoxExamples
from narrated.reward.train import PairSet, example_features


@dataclass
class DemonstrationExamples:
    """Boxes of the segments of a demonstration dataset.

    Attributes:
        positives: rows from the last k frames of each segment (label 1).
        negatives: rows from the first k frames (label 0).
        positive_segment: (P,) segment number of each positive row.
        negative_segment: (Q,) segment number of each negative row.
        segments: segments kept.
        skipped: {reason: count} of segments not used.
    """

    positives: BoxExamples
    negatives: BoxExamples
    positive_segment: np.ndarray
    negative_segment: np.ndarray
    segments: int
    skipped: dict[str, int]

    @property
    def sentences(self) -> list[str]:
        return self.positives.sentences + self.negatives.sentences


def _rows_to_examples(rows: list[tuple], image_size: tuple[int, int], label: float) -> BoxExamples:
    return BoxExamples(
        sentences=[r[0] for r in rows],
        subject_boxes=np.array([r[1] for r in rows], dtype=np.float32).reshape(-1, 4),
        object_boxes=np.array([r[2] for r in rows], dtype=np.float32).reshape(-1, 4),
        image_size=image_size,
        relations=[r[3] for r in rows],
        labels=np.full(len(rows), label, dtype=np.float32),
        pairs=[r[4] for r in rows],
    )


def later_negative_frames(seg, count: int) -> tuple[int, ...]:
    """`count` frames spread over the first half of a segment after its first frames (the arm reaching
    for, lifting and carrying the subject: the utterance is not yet true), none of its last frames."""
    frames = seg.frames[len(seg.negative_frames): len(seg.frames) // 2]
    frames = [f for f in frames if f not in seg.positive_frames]
    if count <= 0 or not frames:
        return ()
    picks = np.unique(np.linspace(0, len(frames) - 1, min(count, len(frames))).round().astype(int))
    return tuple(frames[i] for i in picks)


def demonstration_examples(dataset_path: str | Path, k: int = 3, matcher=None, videos: int | None = None,
                           later_negatives: int = 0):
    """Read a narrated-demonstration dataset into positive/negative box rows per segment.

    Args:
        dataset_path: a dataset folder (`narrated generate` or `narrated ingest`).
        k: frames at each end of a segment (negatives first, positives last).
        matcher: a `PhraseMatcher` (default: catalogue names, then embeddings when installed; minimum score
            the threshold of the detector that filled the boxes, `narrated.detect.matcher_for_dataset`).
        videos: use only the first this many videos (None: all).
        later_negatives: also this many negatives per segment from later frames that are not its last
            (`later_negative_frames`; a variant -- the paper uses only the first frames).

    Returns:
        `DemonstrationExamples`.
    """
    from narrated.demos.format import NVDDataset
    from narrated.demos.segment import segment
    from narrated.detect import detections_from_boxes, match_goal, matcher_for_dataset
    from narrated.language import ParseError, parse_goal

    dataset = NVDDataset(dataset_path)
    matcher = matcher or matcher_for_dataset(dataset.info)  # accepts what the dataset's detector kept
    image_size = tuple(int(v) for v in dataset.info.get("image_size", (128, 128)))
    positive_rows, negative_rows, positive_segment, negative_segment = [], [], [], []
    skipped: dict[str, int] = {}
    kept = 0
    for video_id in dataset.video_ids[:videos]:
        table = dataset.video_frames(video_id).select(["frame_index", "boxes"]).to_pylist()
        boxes = {row["frame_index"]: detections_from_boxes(row["boxes"]) for row in table}
        for seg in segment(dataset.narration(video_id), len(table), dataset.fps, k):
            try:
                goal = parse_goal(seg.utterance)
            except ParseError:
                skipped["unparsed"] = skipped.get("unparsed", 0) + 1
                continue
            found = {}
            negative_frames = seg.negative_frames + later_negative_frames(seg, later_negatives)
            for name, frames in (("negative", negative_frames), ("positive", seg.positive_frames)):
                found[name] = []
                for frame in frames:
                    match = match_goal(goal.subject, goal.object, boxes.get(frame, []), matcher)
                    if match is not None:
                        found[name].append((seg.utterance, match[0].box, match[1].box, goal.relation,
                                            f"{match[0].label}/{match[1].label}"))
            if not found["negative"] or not found["positive"]:
                skipped["not detected"] = skipped.get("not detected", 0) + 1
                continue
            positive_rows += found["positive"]
            negative_rows += found["negative"]
            positive_segment += [kept] * len(found["positive"])
            negative_segment += [kept] * len(found["negative"])
            kept += 1
    return DemonstrationExamples(
        _rows_to_examples(positive_rows, image_size, 1.0),
        _rows_to_examples(negative_rows, image_size, 0.0),
        np.array(positive_segment, dtype=np.int64),
        np.array(negative_segment, dtype=np.int64),
        kept,
        skipped,
    )


def hard_negative_pairs(demos: DemonstrationExamples, with_size: bool) -> PairSet:
    """Every (last-frame, first-frame) pair of each segment, with the segment's utterance."""
    positive = example_features(demos.positives, with_size)
    negative = example_features(demos.negatives, with_size)
    sentences = sorted(set(demos.positives.sentences))
    lookup = {s: i for i, s in enumerate(sentences)}
    pos_index, neg_index = [], []
    for seg in range(demos.segments):
        p = np.flatnonzero(demos.positive_segment == seg)
        n = np.flatnonzero(demos.negative_segment == seg)
        pos_index.append(np.repeat(p, len(n)))
        neg_index.append(np.tile(n, len(p)))
    pos_index = np.concatenate(pos_index) if pos_index else np.zeros(0, dtype=np.int64)
    neg_index = np.concatenate(neg_index) if neg_index else np.zeros(0, dtype=np.int64)
    sentence_index = np.array([lookup[demos.positives.sentences[i]] for i in pos_index], dtype=np.int64)
    return PairSet(sentences, sentence_index, positive[pos_index], negative[neg_index])


#: Relations that cannot hold together with each relation (`narrated.sim.relations`: "in" and "on"
#: exclude every other; a diagonal placement can be both left of and behind, so those are not listed).
EXCLUSIVE = {
    "in": ("on", "behind", "in front of", "left of", "right of"),
    "on": ("in", "behind", "in front of", "left of", "right of"),
    "left of": ("in", "on", "right of"),
    "right of": ("in", "on", "left of"),
    "behind": ("in", "on", "in front of"),
    "in front of": ("in", "on", "behind"),
}


def narrated_negative_pairs(demos: DemonstrationExamples, with_size: bool, per_positive: int = 3,
                            seed: int = 0) -> PairSet:
    """Negatives read from the narration of other demonstrations of the same two objects.

    A last frame of a demonstration narrated "the duck is behind the box" shows the duck *not* in the
    box, nor in front of it: for each last frame of a demonstration with relation R, up to
    `per_positive` last frames of other demonstrations of the same pair (the same matched labels) whose
    relation excludes R (`EXCLUSIVE`) are its negatives. Only the narration is read, never the
    ground truth; like the first frames they are the same objects, in another configuration.
    """
    rng = np.random.default_rng(seed)
    positive = example_features(demos.positives, with_size)
    sentences = sorted(set(demos.positives.sentences))
    lookup = {s: i for i, s in enumerate(sentences)}
    rows = demos.positives
    by_pair: dict[str, list[int]] = {}
    for index, pair in enumerate(rows.pairs):
        by_pair.setdefault(pair, []).append(index)
    pos_index, neg_index = [], []
    for index, (relation, pair) in enumerate(zip(rows.relations, rows.pairs, strict=True)):
        excluded = EXCLUSIVE.get(relation, ())
        pool = [j for j in by_pair[pair] if rows.relations[j] in excluded
                and demos.positive_segment[j] != demos.positive_segment[index]]
        if not pool:
            continue
        chosen = rng.choice(len(pool), size=min(per_positive, len(pool)), replace=False)
        pos_index += [index] * len(chosen)
        neg_index += [pool[c] for c in chosen]
    pos_index, neg_index = np.array(pos_index, dtype=np.int64), np.array(neg_index, dtype=np.int64)
    sentence_index = np.array([lookup[rows.sentences[i]] for i in pos_index], dtype=np.int64)
    return PairSet(sentences, sentence_index, positive[pos_index], positive[neg_index])


def concatenate_pairs(first: PairSet, second: PairSet) -> PairSet:
    """The pairs of `first` then those of `second` (sentence lists merged)."""
    sentences = sorted(set(first.sentences) | set(second.sentences))
    lookup = {s: i for i, s in enumerate(sentences)}
    index = [np.array([lookup[p.sentences[i]] for i in p.sentence_index], dtype=np.int64) for p in (first, second)]
    return PairSet(sentences, np.concatenate(index), np.concatenate([first.positive, second.positive]),
                   np.concatenate([first.negative, second.negative]))


def random_negative_sampler(
    positives: BoxExamples, pool: BoxExamples, with_size: bool, exclude_self: bool = True
) -> Callable[[np.random.Generator], PairSet]:
    """Pairs each positive row with a configuration drawn at random from `pool`, anew every epoch.

    Args:
        positives: the rows whose sentence is true of their boxes.
        pool: where negatives come from (other images of a static set).
        with_size: feature variant.
        exclude_self: when `pool` is `positives`, never pair a row with itself.
    """
    positive = example_features(positives, with_size)
    negative_pool = example_features(pool, with_size)
    sentences = sorted(set(positives.sentences))
    lookup = {s: i for i, s in enumerate(sentences)}
    sentence_index = np.array([lookup[s] for s in positives.sentences], dtype=np.int64)
    same = exclude_self and pool is positives

    def sample(rng: np.random.Generator) -> PairSet:
        draw = rng.integers(len(pool) - int(same), size=len(positives))
        if same:
            draw = draw + (draw >= np.arange(len(positives)))
        return PairSet(sentences, sentence_index, positive, negative_pool[draw])

    return sample


def fixed_sampler(pairs: PairSet) -> Callable[[np.random.Generator], PairSet]:
    """A sampler that returns the same pairs every epoch (hard negatives)."""
    return lambda rng: pairs
