"""`RewardDetector`: the perceptual reward detector of natural-language spatial goals (paper Fig. 3).

Two object detectors (here: detections of the view, matched to the utterance's subject and object
phrases) and the relation module, which scores the pair's box geometry against the sentence; the
predicted threshold turns the score into a binary reward.

>>> from narrated import RewardDetector
>>> det = RewardDetector.load()                 # the default checkpoint shipped in the package
>>> det.score_boxes("the duck is in the red box", subject_box=(60, 60, 70, 70),
...                 object_box=(55, 55, 80, 78), image_size=(128, 128))  # doctest: +SKIP
"""

from __future__ import annotations

import functools
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import torch

from narrated.config.choices import ParserBackend
from narrated.detect.base import Detection, SegmentationDetector, detect_goal
from narrated.detect.matching import PhraseMatcher, match_goal
from narrated.errors import NarratedError
from narrated.goals import Goal
from narrated.language.tokenize import tokenize
from narrated.reward.checkpoint import load_checkpoint, save_checkpoint
from narrated.reward.features import spatial_features
from narrated.reward.word_vectors import word_vectors

#: The checkpoint shipped inside the package (see docs/reward.md for the command that trains it).
DEFAULT_CHECKPOINT = Path(__file__).resolve().parent / "default"


class ObjectNotFoundError(NarratedError, ValueError):
    """The sentence's subject or object is not among the view's (confident) detections.

    Attributes:
        phrase: the phrase that was not found.
        labels: the labels that were detected.
    """

    def __init__(self, sentence: str, phrase: str, labels: list[str]) -> None:
        self.phrase, self.labels = phrase, labels
        seen = ", ".join(labels) if labels else "nothing"
        super().__init__(f"{phrase!r} of {sentence!r} is not in view (detected: {seen})")


class NoProgressHeadError(NarratedError):
    """The checkpoint has no progress head (format 1, or trained with ``--progress-epochs 0``)."""


class RewardDetector:
    """Scores images/boxes against spatial sentences and thresholds the score into a reward.

    Args:
        model: a trained `RelationModule`.
        vocab: its `Vocabulary`.
        config: the checkpoint's config.json content (kept as `self.config`).
        detector: turns a view into detections (default: `SegmentationDetector`, for simulator views; an
            open-vocabulary one, e.g. `narrated.detect.owl.OWLv2Detector`, is asked for the goal's phrases, so
            `score(image_array, sentence)` works on a plain (H, W, 3) image).
        matcher: matches phrases to detections (default: `PhraseMatcher` accepting the detector's
            ``min_score``, else 0.5).
        parser: ``"rule"``, ``"spacy"`` or ``"auto"`` (see `narrated.language.parse`).
    """

    def __init__(self, model, vocab, config: dict[str, Any] | None = None, detector=None, matcher=None,
                 parser: ParserBackend = "rule") -> None:
        self.model = model.eval()
        self.vocab = vocab
        self.config = config or {}
        self.detector = detector or SegmentationDetector()
        self.matcher = matcher or PhraseMatcher(min_score=getattr(self.detector, "min_score", 0.5))
        self.parser = parser
        self.with_size = model.config.with_size
        #: Whether the checkpoint has a progress head (`progress`, `progress_boxes_batch`).
        self.has_progress = model.progress_head is not None
        self._embedding = functools.lru_cache(maxsize=512)(self._embed_uncached)

    # ------------------------------------------------------------------------------------------ I/O

    @classmethod
    def load(cls, path: str | Path | None = None, **kwargs) -> RewardDetector:
        """Load a checkpoint folder (model.safetensors + config.json + vocab.json); the default one if None.

        Raises:
            narrated.reward.checkpoint.CheckpointError: missing, of another version, or tampered with.
        """
        model, vocab, config = load_checkpoint(DEFAULT_CHECKPOINT if path is None else path)
        return cls(model, vocab, config, **kwargs)

    def save(self, path: str | Path) -> Path:
        """Write this detector's checkpoint into a folder."""
        return save_checkpoint(path, self.model, self.vocab, self.config.get("training"))

    # ------------------------------------------------------------------------------------------ language

    def parse(self, sentence: str | Goal) -> Goal:
        """The goal of a sentence (a `Goal` is returned as is).

        Raises:
            narrated.language.ParseError: empty sentence, or not a supported spatial goal.
        """
        if isinstance(sentence, Goal):
            return sentence
        _check_sentence(sentence)
        return _parse_cached(sentence, self.parser)

    def _text(self, sentence: str | Goal) -> str:
        if isinstance(sentence, Goal):
            return sentence.sentence()
        self.parse(sentence)  # raise a clear error on an empty or unparseable sentence
        return sentence

    def _encode(self, sentences: list[str]) -> tuple[np.ndarray, np.ndarray]:
        """Padded word ids and lengths of `sentences`; with word vectors, words the vocabulary lacks are first
        added with their fixed vectors (`RelationModule.add_words`), not read as the unknown word."""
        if self.model.config.word_vectors:
            new = sorted({w for s in sentences for w in tokenize(s)} - set(self.vocab.words))
            if new:
                self.model.add_words(torch.from_numpy(word_vectors(new)))
                self.vocab.add(new)
        return self.vocab.encode(sentences)

    def _embed_uncached(self, sentence: str) -> tuple[torch.Tensor, float, tuple[float, ...]]:
        ids, lengths = self._encode([sentence])
        with torch.no_grad():
            relation, weights = self.model.encode(torch.from_numpy(ids), torch.from_numpy(lengths))
            threshold = float(self.model.threshold(relation)[0])
        return relation[0], threshold, tuple(float(w) for w in weights[0, : lengths[0]])

    def threshold(self, sentence: str | Goal) -> float:
        """The predicted score threshold of a sentence: reward = score > threshold."""
        return self._embedding(self._text(sentence))[1]

    def relation_embedding(self, sentence: str | Goal) -> np.ndarray:
        """The relation embedding v_s of a sentence (float32, 2 x BiLSTM hidden): what the relation module reads.

        No parse is needed: the BiLSTM reads the words as they are (policies conditioned on it use this).
        """
        if not isinstance(sentence, Goal):
            _check_sentence(sentence)
        text = sentence.sentence() if isinstance(sentence, Goal) else sentence
        return self._embedding(text)[0].numpy().astype(np.float32)

    def attention(self, sentence: str | Goal) -> list[tuple[str, float]]:
        """The BiLSTM attention weight of each word (they sum to 1)."""
        text = self._text(sentence)
        return list(zip(tokenize(text), self._embedding(text)[2], strict=True))

    # ------------------------------------------------------------------------------------------ boxes

    def score_boxes_batch(self, sentence: str | Goal, subject_boxes, object_boxes, image_size: tuple[int, int],
                          clip: bool = False) -> np.ndarray:
        """Scores (N,) of N candidate (subject box, object box) placements, in one forward pass.

        Args:
            sentence: the goal sentence (or a `Goal`).
            subject_boxes: (N, 4) pixel boxes ``(x1, y1, x2, y2)``.
            object_boxes: (N, 4), or one (4,) box shared by all rows.
            image_size: (width, height) of the image the boxes are in.
            clip: clip boxes to the image instead of raising for boxes outside it.

        Raises:
            narrated.reward.features.BoxError: NaN, zero-area or (without `clip`) out-of-image boxes.
            narrated.language.ParseError: empty or unparseable sentence.
        """
        subject, obj = self._box_features(subject_boxes, object_boxes, image_size, clip)
        relation = self._embedding(self._text(sentence))[0]
        with torch.no_grad():
            scores = self.model.score_embedded(relation, torch.from_numpy(subject), torch.from_numpy(obj))
        return scores.numpy().astype(np.float64)

    def progress_boxes_batch(self, sentence: str | Goal, subject_boxes, object_boxes, image_size: tuple[int, int],
                             clip: bool = False) -> np.ndarray:
        """Dense progress (N,) in [0, 1] toward the sentence's goal of N placements, in one forward pass.

        0: as far from the goal as a demonstration's start; 1: where narrated demonstrations end. It is
        learned from the same narrated demonstrations as the score (`narrated.reward.progress`); the
        binary reward is still ``score > threshold``.

        Raises:
            NoProgressHeadError: the checkpoint has no progress head.
            narrated.reward.features.BoxError: as `score_boxes_batch`.
        """
        if not self.has_progress:
            version = self.config.get("format_version", 1)
            raise NoProgressHeadError(
                f"this reward checkpoint has no progress head (reward checkpoint format {version}); train one"
                " with `narrated finetune --progress-epochs 20` (the default) to get dense progress")
        subject, obj = self._box_features(subject_boxes, object_boxes, image_size, clip)
        relation = self._embedding(self._text(sentence))[0]
        with torch.no_grad():
            logits = self.model.progress_logits(relation, torch.from_numpy(subject), torch.from_numpy(obj))
        return torch.sigmoid(logits).numpy().astype(np.float64)

    def _box_features(self, subject_boxes, object_boxes, image_size: tuple[int, int],
                      clip: bool) -> tuple[np.ndarray, np.ndarray]:
        subject = spatial_features(subject_boxes, image_size, self.with_size, clip)
        obj = spatial_features(object_boxes, image_size, self.with_size, clip)
        if len(obj) == 1 and len(subject) > 1:
            obj = np.repeat(obj, len(subject), axis=0)
        if len(obj) != len(subject):
            raise ValueError(f"{len(subject)} subject boxes but {len(obj)} object boxes")
        return subject, obj

    def reward_boxes_batch(self, sentence: str | Goal, subject_boxes, object_boxes, image_size: tuple[int, int],
                           clip: bool = False) -> np.ndarray:
        """Binary rewards (N,) bool of N placements (score > predicted threshold)."""
        scores = self.score_boxes_batch(sentence, subject_boxes, object_boxes, image_size, clip)
        return scores > self.threshold(sentence)

    def score_boxes(self, sentence: str | Goal, subject_box, object_box, image_size: tuple[int, int]) -> float:
        """The score of one subject box and object box (pixels, ``(x1, y1, x2, y2)``) in an image."""
        return float(self.score_boxes_batch(sentence, [subject_box], [object_box], image_size)[0])

    def reward_boxes(self, sentence: str | Goal, subject_box, object_box, image_size: tuple[int, int]) -> bool:
        """Whether one subject/object box pair achieves the sentence's goal."""
        return self.score_boxes(sentence, subject_box, object_box, image_size) > self.threshold(sentence)

    # ------------------------------------------------------------------------------------------ views

    def locate(self, view: Any, sentence: str | Goal) -> tuple[Detection, Detection]:
        """The detections of the sentence's subject and object in a view.

        Args:
            view: a `narrated.sim.View` (run through `self.detector`) or a list of `Detection`s.
            sentence: the goal sentence.

        Raises:
            ObjectNotFoundError: the subject or object is not detected with enough score.
            TypeError: `view` is a path or file name, or a list of something other than `Detection`s, or
                `sentence` is neither a string nor a `Goal`.
        """
        _check_view(view, sentence)
        goal = self.parse(sentence)
        detections = list(view) if isinstance(view, Sequence) else detect_goal(self.detector, view, goal.subject,
                                                                                 goal.object)
        found = match_goal(goal.subject, goal.object, detections, self.matcher)
        if found is None:
            labels = [d.label for d in detections]
            missing = goal.subject if self.matcher.match(goal.subject, detections) is None else goal.object
            raise ObjectNotFoundError(str(sentence), missing, labels)
        return found

    def score(self, view: Any, sentence: str | Goal, image_size: tuple[int, int] | None = None) -> float:
        """The score of a view (a render with its detections) for a sentence.

        Args:
            view: a `narrated.sim.View`, an (H, W, 3) image (with an open-vocabulary detector), or a list of
                `Detection`s (then give `image_size`).
            sentence: the goal sentence.
            image_size: (width, height); read from ``view.rgb`` (or the image) when omitted.
        """
        subject, obj, size = self._located(view, sentence, image_size)
        return self.score_boxes(sentence, subject, obj, size)

    def _located(self, view: Any, sentence: str | Goal, image_size: tuple[int, int] | None):
        """(subject box, object box, image size) of the sentence's objects in a view (see `score`)."""
        if image_size is None and isinstance(view, Sequence) and not isinstance(view, str | bytes):
            raise TypeError("a list view of Detection objects has no image: give image_size=(width, height)")
        subject, obj = self.locate(view, sentence)
        rgb = getattr(view, "rgb", view)
        return subject.box, obj.box, image_size or (rgb.shape[1], rgb.shape[0])

    def progress(self, view: Any, sentence: str | Goal, image_size: tuple[int, int] | None = None) -> float:
        """Dense progress in [0, 1] of a view toward the sentence's goal (arguments as `score`).

        Raises:
            NoProgressHeadError: the checkpoint has no progress head.
            ObjectNotFoundError: as `score`.
        """
        subject, obj, size = self._located(view, sentence, image_size)
        return float(self.progress_boxes_batch(sentence, [subject], [obj], size)[0])

    def reward(self, view: Any, sentence: str | Goal, image_size: tuple[int, int] | None = None) -> bool:
        """Whether a view shows the sentence's goal achieved (score > predicted threshold)."""
        return self.score(view, sentence, image_size) > self.threshold(sentence)

    # ------------------------------------------------------------------------------------------ evaluation

    def score_examples(self, examples) -> tuple[np.ndarray, np.ndarray]:
        """(scores, thresholds) of every row of a `BoxExamples` (no parsing; for benchmarks)."""
        from narrated.reward.train import example_features

        features = torch.from_numpy(example_features(examples, self.with_size))
        half = features.shape[1] // 2
        sentences = sorted(set(examples.sentences))
        lookup = {s: i for i, s in enumerate(sentences)}
        ids, lengths = self._encode(sentences)
        with torch.no_grad():
            relation, _ = self.model.encode(torch.from_numpy(ids), torch.from_numpy(lengths))
            relation = relation[torch.tensor([lookup[s] for s in examples.sentences], dtype=torch.long)]
            scores = self.model.score_embedded(relation, features[:, :half], features[:, half:])
            thresholds = self.model.threshold(relation)
        return scores.numpy().astype(np.float64), thresholds.numpy().astype(np.float64)


def _check_sentence(sentence: Any) -> None:
    if not isinstance(sentence, str):
        raise TypeError(f"sentence must be a str or a narrated.Goal, not {type(sentence).__name__} ({sentence!r:.60})")


def _check_view(view: Any, sentence: Any) -> None:
    """Refuse, with a clear `TypeError`, the arguments `locate` cannot use."""
    import os

    if not isinstance(sentence, str | Goal):
        raise TypeError(f"sentence must be a str or a narrated.Goal, not {type(sentence).__name__}")
    if isinstance(view, str | bytes | os.PathLike):
        raise TypeError(f"view must be a rendered view (narrated.sim.View), an image array or a list of Detection, "
                        f"not the path {view!r}: load the image first")
    if isinstance(view, Sequence) and not all(isinstance(d, Detection) for d in view):
        kinds = sorted({type(d).__name__ for d in view if not isinstance(d, Detection)})
        raise TypeError(f"a list view must hold narrated.detect.Detection objects, not {', '.join(kinds)}")


@functools.lru_cache(maxsize=1024)
def _parse_cached(sentence: str, backend: ParserBackend) -> Goal:
    from narrated.language import parse_goal

    return parse_goal(sentence, backend)
