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

import re
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import get_args

import numpy as np
import torch

from narrated.config.choices import NegativeScope
from narrated.demos.dataset import NVDDataset
from narrated.demos.segment import Segment, segment
from narrated.detect import detections_from_boxes, match_goal, matcher_for_dataset
from narrated.goals import Goal
from narrated.language import ParseError, parse_goal
from narrated.reward.scenes import BoxExamples
from narrated.reward.train import PairSet, example_features
from narrated.sim.narration import RELATION_PHRASES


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


def rows_to_examples(rows: list[tuple], image_size: tuple[int, int], label: float) -> BoxExamples:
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
    positive_rows, negative_rows, positive_segment, negative_segment = [], [], [], []
    skipped: dict[str, int] = {}
    kept = 0
    image_size = (128, 128)
    for read in read_segments(dataset_path, k, matcher, videos, skipped):
        image_size = read.image_size
        negative_frames = read.segment.negative_frames + later_negative_frames(read.segment, later_negatives)
        found = {name: read.rows(frames)
                 for name, frames in (("negative", negative_frames), ("positive", read.segment.positive_frames))}
        if not found["negative"] or not found["positive"]:
            skipped["not detected"] = skipped.get("not detected", 0) + 1
            continue
        positive_rows += found["positive"]
        negative_rows += found["negative"]
        positive_segment += [kept] * len(found["positive"])
        negative_segment += [kept] * len(found["negative"])
        kept += 1
    return DemonstrationExamples(
        rows_to_examples(positive_rows, image_size, 1.0),
        rows_to_examples(negative_rows, image_size, 0.0),
        np.array(positive_segment, dtype=np.int64),
        np.array(negative_segment, dtype=np.int64),
        kept,
        skipped,
    )


@dataclass(frozen=True)
class ReadSegment:
    """One demonstration segment of a dataset, its parsed goal and the detections of its video's frames."""

    segment: Segment
    goal: Goal
    boxes: dict[int, list]
    matcher: object
    image_size: tuple[int, int]

    def rows(self, frames) -> list[tuple]:
        """Box rows (sentence, subject box, object box, relation, labels) of the `frames` where both the
        goal's subject and object are detected."""
        return _matched_rows(self.segment.utterance, self.goal, frames, self.boxes, self.matcher)


def read_segments(dataset_path: str | Path, k: int = 3, matcher=None, videos: int | None = None,
                  skipped: dict[str, int] | None = None) -> Iterator[ReadSegment]:
    """The segments of a narrated-demonstration dataset whose utterance parses, video by video.

    Args:
        dataset_path: a dataset folder (`narrated generate` or `narrated ingest`).
        k: frames at each end of a segment (`narrated.demos.segment.segment`).
        matcher: a `PhraseMatcher` (default: the one the dataset's detector calls for,
            `narrated.detect.matcher_for_dataset`).
        videos: only the first this many videos (None: all).
        skipped: counts ``"unparsed"`` segments into this dict.
    """
    dataset = NVDDataset(dataset_path)
    matcher = matcher or matcher_for_dataset(dataset.info)  # accepts what the dataset's detector kept
    image_size = tuple(int(v) for v in dataset.info.get("image_size", (128, 128)))
    skipped = {} if skipped is None else skipped
    for video_id in dataset.video_ids[:videos]:
        dataset.check_frame_size(video_id)  # the boxes are normalised by info.json's image_size
        table = dataset.video_frames(video_id).select(["frame_index", "boxes"]).to_pylist()
        boxes = {row["frame_index"]: detections_from_boxes(row["boxes"]) for row in table}
        for seg in segment(dataset.narration(video_id), len(table), dataset.fps, k):
            try:
                goal = parse_goal(seg.utterance)
            except ParseError:
                skipped["unparsed"] = skipped.get("unparsed", 0) + 1
                continue
            yield ReadSegment(seg, goal, boxes, matcher, image_size)


def _matched_rows(utterance: str, goal, frames, boxes: dict, matcher) -> list[tuple]:
    """One row (sentence, subject box, object box, relation, labels) per frame of `frames` in which both the
    goal's subject and object are found among that frame's `boxes`."""
    rows = []
    for frame in frames:
        match = match_goal(goal.subject, goal.object, boxes.get(frame, []), matcher)
        if match is not None:
            rows.append((utterance, match[0].box, match[1].box, goal.relation, f"{match[0].label}/{match[1].label}"))
    return rows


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


#: Which other demonstrations `narrated_negative_pairs` draws from: the same two objects (matched
#: labels), a reference of the same kind (its label's last word: "bowl" of "blue bowl") with any
#: subject, or any pair.
NEGATIVE_SCOPES: tuple[str, ...] = get_args(NegativeScope)


def _scope_key(pair: str, scope: str) -> str:
    if scope not in NEGATIVE_SCOPES:
        raise ValueError(f"scope must be one of {', '.join(NEGATIVE_SCOPES)}, not {scope!r}")
    return {"pair": pair, "reference": pair.split("/")[-1].split()[-1], "any": ""}[scope]


def narrated_negative_pairs(demos: DemonstrationExamples, with_size: bool, per_positive: int = 3,
                            seed: int = 0, scope: NegativeScope = "pair") -> PairSet:
    """Negatives read from the narration of other demonstrations of the same two objects.

    A last frame of a demonstration narrated "the duck is behind the box" shows the duck *not* in the
    box, nor in front of it: for each last frame of a demonstration with relation R, up to
    `per_positive` last frames of other demonstrations of the same pair (the same matched labels) whose
    relation excludes R (`EXCLUSIVE`) are its negatives. Only the narration is read, never the
    ground truth; like the first frames they are the same objects, in another configuration.
    ``scope="reference"`` draws them from every demonstration with the same kind of reference (any
    subject: "the lego is behind the bowl" shows a configuration that is not "in the bowl" whichever
    subject stands there), ``scope="any"`` from every demonstration.
    """
    rng = np.random.default_rng(seed)
    positive = example_features(demos.positives, with_size)
    sentences = sorted(set(demos.positives.sentences))
    lookup = {s: i for i, s in enumerate(sentences)}
    rows = demos.positives
    by_pair: dict[str, list[int]] = {}
    keys = [_scope_key(pair, scope) for pair in rows.pairs]
    for index, key in enumerate(keys):
        by_pair.setdefault(key, []).append(index)
    pos_index, neg_index = [], []
    for index, (relation, key) in enumerate(zip(rows.relations, keys, strict=True)):
        excluded = EXCLUSIVE.get(relation, ())
        pool = [j for j in by_pair[key] if rows.relations[j] in excluded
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

    def reindex(pairs: PairSet, index: np.ndarray) -> np.ndarray:
        return np.array([lookup[pairs.sentences[i]] for i in index], dtype=np.int64)

    index = [reindex(p, p.sentence_index) for p in (first, second)]
    crossed = None
    if first.negative_sentence_index is not None or second.negative_sentence_index is not None:
        crossed = np.concatenate([reindex(p, p.negative_sentences()) for p in (first, second)])
    return PairSet(sentences, np.concatenate(index), np.concatenate([first.positive, second.positive]),
                   np.concatenate([first.negative, second.negative]), crossed)


def counterfactual_sentence(utterance: str, relation: str, other: str, rng: np.random.Generator) -> str | None:
    """`utterance` with its phrase of `relation` replaced by a phrase of `other` (a motion phrase for a motion
    phrase where `other` has one: "into" -> "onto"), the rest of the wording kept; None if no phrase of
    `relation` is found in it (the last, longest occurrence is replaced)."""
    static, motion = RELATION_PHRASES[relation]
    for phrase in sorted(static + motion, key=len, reverse=True):
        found = list(re.finditer(rf"(?<![\w'-]){re.escape(phrase)}(?![\w'-])", utterance, flags=re.IGNORECASE))
        if found:
            other_static, other_motion = RELATION_PHRASES[other]
            choices = other_motion if phrase in motion and other_motion else other_static
            start, end = found[-1].span()
            return utterance[:start] + choices[int(rng.integers(len(choices)))] + utterance[end:]
    return None


def sentence_negative_pairs(demos: DemonstrationExamples, with_size: bool, per_positive: int = 2,
                            seed: int = 0) -> PairSet:
    """Negatives that change the sentence, not the frame: each last frame under its own utterance against the
    same frame under the utterance with another relation that the narrated one excludes (`EXCLUSIVE`:
    "the orange is in the bowl" -> "the orange is on the bowl"), `per_positive` of them, the relation drawn
    at random. Only the narration is read; the rewording keeps everything but the relation phrase, so no
    wording but the relation tells the two apart (`counterfactual_sentence`)."""
    rng = np.random.default_rng(seed)
    rows = demos.positives
    features = example_features(rows, with_size)
    chosen: list[tuple[int, str, str]] = []
    for index, (sentence, relation) in enumerate(zip(rows.sentences, rows.relations, strict=True)):
        others = EXCLUSIVE.get(relation, ())
        if relation not in RELATION_PHRASES or not others:
            continue
        for pick in rng.choice(len(others), size=min(per_positive, len(others)), replace=False):
            reworded = counterfactual_sentence(sentence, relation, others[int(pick)], rng)
            if reworded is not None and reworded != sentence:
                chosen.append((index, sentence, reworded))
    sentences = sorted({s for _, true, false in chosen for s in (true, false)})
    lookup = {s: i for i, s in enumerate(sentences)}
    rows_index = np.array([i for i, _, _ in chosen], dtype=np.int64)
    width = features.shape[1]
    picked = features[rows_index] if len(rows_index) else np.zeros((0, width), dtype=np.float32)
    return PairSet(sentences, np.array([lookup[t] for _, t, _ in chosen], dtype=np.int64), picked, picked.copy(),
                   np.array([lookup[f] for _, _, f in chosen], dtype=np.int64))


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


def _exclusive_candidates(rows: BoxExamples, segments: np.ndarray, scope: str) -> tuple[np.ndarray, np.ndarray]:
    """(positive row, candidate row) index arrays: every last frame of another segment within `scope`
    whose narrated relation excludes the positive's (`EXCLUSIVE`)."""
    keys = [_scope_key(pair, scope) for pair in rows.pairs]
    relations = np.array(rows.relations)
    by_key: dict[str, np.ndarray] = {}
    for key in dict.fromkeys(keys):
        by_key[key] = np.flatnonzero(np.array(keys) == key)
    first, second = [], []
    for index, (relation, key) in enumerate(zip(rows.relations, keys, strict=True)):
        pool = by_key[key]
        pool = pool[np.isin(relations[pool], EXCLUSIVE.get(relation, ())) & (segments[pool] != segments[index])]
        first.append(np.full(len(pool), index))
        second.append(pool)
    if not first:
        return np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64)
    return np.concatenate(first).astype(np.int64), np.concatenate(second).astype(np.int64)


def mined_negative_sampler(demos: DemonstrationExamples, with_size: bool, model, vocab, fixed: PairSet,
                           per_positive: int = 3, scope: NegativeScope = "reference",
                           ) -> Callable[[np.random.Generator], PairSet]:
    """The `fixed` pairs plus, each epoch, the `per_positive` narrated negatives the model scores highest.

    Candidates are the last frames of other demonstrations within `scope` (see `narrated_negative_pairs`)
    whose narrated relation excludes the positive's -- only the narration is read. Of these the current
    model's most confusing ones (highest score under the positive's sentence) are paired with it: the
    rare "behind the bowl" frame that the module would call "in the bowl" is found and taught, instead
    of waiting for a random draw to pick it.
    """
    rows = demos.positives
    features = torch.from_numpy(example_features(rows, with_size))
    half = features.shape[1] // 2
    positive_index, candidate_index = _exclusive_candidates(rows, demos.positive_segment, scope)
    sentences = sorted(set(rows.sentences) | set(fixed.sentences))
    lookup = {s: i for i, s in enumerate(sentences)}
    row_sentence = np.array([lookup[s] for s in rows.sentences], dtype=np.int64)
    fixed_index = np.array([lookup[fixed.sentences[i]] for i in fixed.sentence_index], dtype=np.int64)
    fixed_crossed = None if fixed.negative_sentence_index is None else np.array(
        [lookup[fixed.sentences[i]] for i in fixed.negative_sentence_index], dtype=np.int64)
    ids, lengths = vocab.encode(sentences)

    def sample(rng: np.random.Generator) -> PairSet:
        if len(positive_index) == 0:
            return PairSet(sentences, fixed_index, fixed.positive, fixed.negative, fixed_crossed)
        was_training = model.training
        model.eval()
        with torch.no_grad():
            relation, _ = model.encode(torch.from_numpy(ids), torch.from_numpy(lengths))
            relation = relation[torch.from_numpy(row_sentence[positive_index])]
            candidate = features[torch.from_numpy(candidate_index)]
            scores = model.score_embedded(relation, candidate[:, :half], candidate[:, half:]).numpy()
        model.train(was_training)
        # Hardest first within each positive: sort by (positive, -score), keep the first few of each.
        order = np.lexsort((-scores + rng.uniform(0, 1e-6, len(scores)), positive_index))
        ranked = positive_index[order]
        starts = np.searchsorted(ranked, ranked, side="left")
        keep = order[(np.arange(len(order)) - starts) < per_positive]
        chosen_pos, chosen_neg = positive_index[keep], candidate_index[keep]
        crossed = None if fixed_crossed is None else np.concatenate([fixed_crossed, row_sentence[chosen_pos]])
        return PairSet(sentences, np.concatenate([fixed_index, row_sentence[chosen_pos]]),
                       np.concatenate([fixed.positive, features[chosen_pos].numpy()]),
                       np.concatenate([fixed.negative, features[chosen_neg].numpy()]), crossed)

    return sample


def shift_features(features: np.ndarray, shift: np.ndarray, zoom: np.ndarray) -> np.ndarray:
    """CMN features ``[x1, y1, x2, y2, area(, w, h)]`` of boxes seen by a camera moved by `shift` (image
    fractions, (N, 2)) and zoomed by `zoom` (N,) about the image centre; the same for every box of a row."""
    out = features.copy()
    size = features.shape[1] // 2
    for start in (0, size):
        corners = out[:, start:start + 4] * zoom[:, None] + np.tile(2 * shift, 2)
        out[:, start:start + 4] = corners
        out[:, start + 4] *= zoom**2
        if size == 7:
            out[:, start + 5:start + 7] *= zoom[:, None]
    return out.astype(np.float32)


def shifted_sampler(sampler: Callable[[np.random.Generator], PairSet], max_shift: float = 0.1,
                    max_zoom: float = 0.1) -> Callable[[np.random.Generator], PairSet]:
    """Each epoch, every configuration seen through a slightly moved camera: both boxes of a row shifted
    by the same random offset (up to `max_shift` of the image in x and y) and zoomed by the same factor
    (within ``1 +- max_zoom``). No relation changes with that, but the absolute image position of the
    pair does, so the scorer cannot tie a relation to where in the image a few demonstrations were."""
    if max_shift <= 0 and max_zoom <= 0:
        return sampler

    def sample(rng: np.random.Generator) -> PairSet:
        pairs = sampler(rng)
        moved = []
        for features in (pairs.positive, pairs.negative):
            shift = rng.uniform(-max_shift, max_shift, (len(features), 2))
            zoom = rng.uniform(1 - max_zoom, 1 + max_zoom, len(features))
            moved.append(shift_features(features, shift, zoom))
        return PairSet(pairs.sentences, pairs.sentence_index, *moved, pairs.negative_sentence_index)

    return sample
