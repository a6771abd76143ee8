"""A dense reward learned from the same narrated demonstrations: per-frame progress toward the goal.

The paper's detector gives a binary reward: the score S against a predicted threshold. Between "not
yet" and "done" a policy learns nothing from it. The progress head (`narrated.reward.model.ProgressHead`)
adds a value in [0, 1] per frame, learned from every frame of every demonstration -- not only its first
and last k -- without reading any ground truth:

* **Targets from the narrated demonstration itself.** Within a segment (the frames of one utterance),
  the configuration of a frame is the subject box's position relative to the object box: the offsets of
  their centres (x) and bottom edges (y), in image fractions. The default target (``"path"``) of a frame
  is the share of the way the configuration has travelled by then, of all the way it travels in the
  segment (vertical image motion weighted by `VERTICAL_WEIGHT`; moves under `MIN_STEP` per frame are
  detection jitter and count as none): 0 while the arm
  reaches for the subject, rising while it is lifted, carried and lowered, 1 once it rests where the
  demonstration ends. It rises monotonically by construction, and a subject held high above the
  goal -- where a policy's subject is during its moves -- is already most of the way. The variant
  ``"distance"`` is ``clip(1 - D_t / D_0, 0, 1)`` with D the distance to the end configuration (the mean
  of the last k frames); a lifted subject is far from that in the image, so it stays low until the
  subject is lowered (validation, 6 held-out videos: VOC 0.88 / Pearson r 0.80 against 0.91 / 0.89 for
  "path"; docs/reward.md). The first k frames are 0 and the last k are 1, as the hinge's negatives and
  positives. Segments whose start is closer than `MIN_START_DISTANCE` to their end say nothing about
  progress and are left out.
* **Narrated negatives** (the reward's own recipe, `narrated.reward.pairs.narrated_negative_pairs`): the
  last frames of other demonstrations of the same two objects whose narrated relation excludes this one
  get target 0 under this one's sentence -- "the duck is behind the box" is no progress toward "the duck
  is in the box", however close behind it stands. This is ReWiND's "rewound" negative (a trajectory that
  goes elsewhere) in the form a per-frame model can use: a reversed clip would give the same frames
  contradictory targets.
* **A slightly moved camera**, as in fine-tuning (`narrated.reward.pairs.shifted_sampler`): each epoch
  both boxes of a row are shifted and zoomed together.

The head has its own geometry MLP and reads the relation embedding detached, so training it changes
neither the score, nor the threshold, nor the binary reward (a test checks the weights). Loss: binary
cross-entropy against the soft targets.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from torch.nn import functional as F  # noqa: N812

from narrated.config.choices import ProgressTarget
from narrated.progressbar import bar
from narrated.reward.pairs import EXCLUSIVE, read_segments, rows_to_examples, shift_features
from narrated.reward.scenes import BoxExamples
from narrated.reward.train import example_features

#: Segments whose start configuration is closer than this (image fractions) to their end are left out.
MIN_START_DISTANCE = 0.02


@dataclass
class ProgressSet:
    """Training rows of the progress head.

    Attributes:
        examples: one (sentence, subject box, object box) row per frame.
        targets: (N,) float32 progress targets in [0, 1].
        segment: (N,) the segment of each row (-1 for narrated negatives borrowed from another segment).
        segments: segments that gave rows.
        skipped: {reason: count} of segments not used.
    """

    examples: BoxExamples
    targets: np.ndarray
    segment: np.ndarray
    segments: int
    skipped: dict[str, int]


def configuration(subject_boxes: np.ndarray, object_boxes: np.ndarray, image_size: tuple[int, int]) -> np.ndarray:
    """(N, 2) subject-relative-to-object configuration: centre-x offset and bottom-edge offset, in image
    fractions (what moves when a subject is carried to a place beside, behind or into the object)."""
    width, height = image_size
    subject, obj = np.asarray(subject_boxes, dtype=np.float64), np.asarray(object_boxes, dtype=np.float64)
    dx = ((subject[:, 0] + subject[:, 2]) - (obj[:, 0] + obj[:, 2])) / (2 * width)
    dy = (subject[:, 3] - obj[:, 3]) / height
    return np.stack([dx, dy], axis=1)


#: Per-frame moves of the configuration smaller than this (image fractions) are detection jitter, not motion.
MIN_STEP = 0.004
#: Weight of vertical image motion in the "path" target: most of it is the lift and the lowering, which do not
#: move the subject over the table (chosen on the validation videos: 1.0 -> Pearson r 0.877, 0.5 -> 0.887,
#: 0.25 -> 0.892; VOC 0.908-0.909 for all three).
VERTICAL_WEIGHT = 0.25


def segment_targets(subject_boxes: np.ndarray, object_boxes: np.ndarray, image_size: tuple[int, int],
                    first: int, last: int, target: ProgressTarget = "path") -> np.ndarray | None:
    """Progress targets (T,) of one segment's detected frames (in order), or None when it hardly moves.

    Args:
        subject_boxes, object_boxes: (T, 4) pixel boxes of the frames where both are detected.
        image_size: (width, height).
        first: how many of the rows are the segment's first k frames (target 0).
        last: how many of the rows are its last k frames (target 1; their mean is the end configuration).
        target: "path" (the share of the way the configuration has travelled, see the module docstring)
            or "distance" (``1 - D_t / D_0``, D the distance to the end configuration).
    """
    config = configuration(subject_boxes, object_boxes, image_size)
    if first == 0 or last == 0:
        return None
    end = config[-last:].mean(axis=0)
    distance = np.linalg.norm(config - end, axis=1)
    if float(distance[:first].mean()) < MIN_START_DISTANCE:
        return None
    if target == "distance":
        targets = np.clip(1.0 - distance / float(distance[:first].mean()), 0.0, 1.0)
    else:
        steps = np.linalg.norm(np.diff(config, axis=0) * np.array([1.0, VERTICAL_WEIGHT]), axis=1)
        steps[steps < MIN_STEP] = 0.0
        travelled = np.concatenate([[0.0], np.cumsum(steps)])
        targets = travelled / travelled[-1] if travelled[-1] > 0 else np.zeros(len(config))
    targets[:first], targets[-last:] = 0.0, 1.0
    return targets.astype(np.float32)


def progress_set(dataset_path: str | Path, k: int = 3, matcher=None, videos: int | None = None,
                 negatives: int = 3, seed: int = 0, target: ProgressTarget = "path") -> ProgressSet:
    """Read a narrated-demonstration dataset into progress rows (see the module docstring).

    Args:
        dataset_path: a dataset folder.
        k: frames at each end of a segment.
        matcher: a `PhraseMatcher` (default: the dataset's, as `narrated.reward.pairs.demonstration_examples`).
        videos: only the first this many videos.
        negatives: narrated negatives (target 0) per segment, from other segments of the same pair whose
            narrated relation excludes its own; 0: none.
        seed: seed of drawing them.
        target: how a frame's target is computed (`segment_targets`).
    """
    rows: list[tuple] = []
    targets: list[np.ndarray] = []
    owners: list[np.ndarray] = []
    ends: list[tuple] = []  # (segment, relation, pair, last rows) of each kept segment
    skipped: dict[str, int] = {}
    image_size = (128, 128)
    for read in read_segments(dataset_path, k, matcher, videos, skipped):
        image_size = read.image_size
        seg = read.segment
        found = read.rows(seg.frames)
        first = len(read.rows(seg.negative_frames))
        last = len(read.rows(seg.positive_frames))
        subject = np.array([r[1] for r in found], dtype=np.float64).reshape(-1, 4)
        obj = np.array([r[2] for r in found], dtype=np.float64).reshape(-1, 4)
        frame_targets = segment_targets(subject, obj, image_size, first, last, target) if found else None
        if frame_targets is None:
            skipped["no motion or not detected"] = skipped.get("no motion or not detected", 0) + 1
            continue
        index = len(ends)
        rows += found
        targets.append(frame_targets)
        owners.append(np.full(len(found), index))
        ends.append((index, read.goal.relation, found[-1][4], found[-last:], seg.utterance))
    rows, targets, owners = _add_negatives(rows, targets, owners, ends, negatives, seed)
    examples = rows_to_examples(rows, image_size, -1.0)
    return ProgressSet(examples, np.concatenate(targets) if targets else np.zeros(0, np.float32),
                       np.concatenate(owners) if owners else np.zeros(0, np.int64), len(ends), skipped)


def _add_negatives(rows, targets, owners, ends, per_segment: int, seed: int):
    """Append, per segment, up to `per_segment` last frames of other segments of the same pair whose
    relation excludes its own, read with its sentence, target 0."""
    if per_segment <= 0:
        return rows, targets, owners
    rng = np.random.default_rng(seed)
    rows, targets, owners = list(rows), list(targets), list(owners)
    for _index, relation, pair, _last, utterance in ends:
        pool = [last for _, other, other_pair, last, _ in ends
                if other_pair == pair and other in EXCLUSIVE.get(relation, ())]
        candidates = [row for last in pool for row in last]
        if not candidates:
            continue
        chosen = rng.choice(len(candidates), size=min(per_segment, len(candidates)), replace=False)
        borrowed = [(utterance, *candidates[c][1:]) for c in chosen]
        rows += borrowed
        targets.append(np.zeros(len(borrowed), np.float32))
        owners.append(np.full(len(borrowed), -1))
    return rows, targets, owners


@dataclass(frozen=True)
class ProgressSettings:
    """Optimisation of the progress head.

    Attributes:
        epochs: passes over the rows.
        batch_size: rows per step.
        lr: Adam learning rate.
        shift: each epoch, both boxes of a row shifted and zoomed together by up to this (0: off).
        seed: seed of initialisation, shuffling and shifts.
    """

    epochs: int = 20
    batch_size: int = 256
    lr: float = 3e-3
    shift: float = 0.1
    seed: int = 0


def train_progress(model, vocab, rows: ProgressSet, settings: ProgressSettings,
                   progress: bool = False) -> list[dict[str, float]]:
    """Attach a fresh progress head to `model` and train only it; returns per-epoch metrics.

    The rest of the module is untouched: its parameters are not in the optimizer and the head reads the
    relation embedding detached (computed once per sentence in eval mode, so word dropout does not apply).
    """
    model.add_progress_head(settings.seed)
    head = model.progress_head
    rng = np.random.default_rng(settings.seed)
    generator = torch.Generator().manual_seed(settings.seed)
    features = example_features(rows.examples, model.config.with_size)
    half = features.shape[1] // 2
    sentences = sorted(set(rows.examples.sentences))
    lookup = {s: i for i, s in enumerate(sentences)}
    sentence_index = torch.tensor([lookup[s] for s in rows.examples.sentences], dtype=torch.long)
    model.eval()
    with torch.no_grad():
        ids, lengths = vocab.encode(sentences)
        relations = model.encode(torch.from_numpy(ids), torch.from_numpy(lengths))[0]
    targets = torch.from_numpy(rows.targets.astype(np.float32))
    optimizer = torch.optim.Adam(head.parameters(), lr=settings.lr)
    history = []
    head.train()
    for _epoch in bar(range(settings.epochs), desc="progress head", disable=not progress, leave=False):
        began = time.perf_counter()
        moved = features
        if settings.shift > 0:
            moved = shift_features(features, rng.uniform(-settings.shift, settings.shift, (len(features), 2)),
                                    rng.uniform(1 - settings.shift, 1 + settings.shift, len(features)))
        moved_t = torch.from_numpy(moved)
        order = torch.randperm(len(features), generator=generator)
        total, steps = 0.0, 0
        for first in range(0, len(order), settings.batch_size):
            batch = order[first:first + settings.batch_size]
            logits = model.progress_logits(relations[sentence_index[batch]], moved_t[batch, :half],
                                           moved_t[batch, half:])
            loss = F.binary_cross_entropy_with_logits(logits, targets[batch])
            optimizer.zero_grad()
            loss.backward()
            optimizer.step()
            total, steps = total + loss.item(), steps + 1
        history.append({"progress_bce": total / max(1, steps), "seconds": time.perf_counter() - began})
    head.eval()
    return history
