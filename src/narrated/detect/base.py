"""Object detections behind one protocol, and the detector that reads them off simulator renders.

Every detector is a callable ``detect(view) -> list[Detection]``; the reward detector and the policy
only ever see `Detection`s (label, box, score), never segmentation masks or simulator handles, so a
real detector (`narrated.detect.frcnn`) can stand in for the simulator's.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Protocol, runtime_checkable

import numpy as np

Box = tuple[float, float, float, float]


@dataclass(frozen=True)
class Detection:
    """One detected object.

    Attributes:
        label: the category as a detector names it, e.g. ``"red box"`` (colour, then catalogue name).
        box: pixel box ``(x1, y1, x2, y2)``, x right, y down, x2/y2 exclusive.
        score: detector confidence in [0, 1].
        object_id: the simulator handle or dataset object id when known, else None (bookkeeping only).
    """

    label: str
    box: Box
    score: float = 1.0
    object_id: int | None = None


@runtime_checkable
class Detector(Protocol):
    """Anything that turns a view into detections."""

    def __call__(self, view: Any) -> list[Detection]:
        """Detect the objects of `view` (an object with ``rgb`` and, for simulator detectors, masks)."""


@dataclass(frozen=True)
class NoiseModel:
    """How `SegmentationDetector` corrupts perfect mask boxes to behave like a learned detector.

    The defaults are off (perfect boxes). ``NoiseModel.realistic()`` gives the documented "real
    detector" setting: 2 % of the box size of jitter per side, 3 % missed detections, 2 % wrong labels,
    and scores drawn from Beta(8, 1.5) (mostly 0.7-1.0; a missed or mislabelled box scores lower).

    Attributes:
        jitter: standard deviation of each box side's shift, as a fraction of the box's width/height.
        miss_rate: probability that a visible object is not detected.
        wrong_label_rate: probability that a detection carries another visible object's label.
        score_beta: (a, b) of the Beta distribution scores are drawn from; None gives score 1.0.
        min_pixels: objects whose box is smaller than this many pixels on a side are not detected.
    """

    jitter: float = 0.0
    miss_rate: float = 0.0
    wrong_label_rate: float = 0.0
    score_beta: tuple[float, float] | None = None
    min_pixels: float = 1.0

    @classmethod
    def realistic(cls) -> NoiseModel:
        """The documented noisy setting (see the class docstring)."""
        return cls(jitter=0.02, miss_rate=0.03, wrong_label_rate=0.02, score_beta=(8.0, 1.5), min_pixels=2.0)


class SegmentationDetector:
    """A detector for simulator renders: boxes from the segmentation mask, labels from the catalogue.

    Args:
        noise: how to corrupt the perfect boxes (default: none).
        seed: seed of the noise generator (same seed, same detections for the same views).
    """

    def __init__(self, noise: NoiseModel | None = None, seed: int = 0) -> None:
        self.noise = noise or NoiseModel()
        self.rng = np.random.default_rng(seed)

    def __call__(self, view: Any) -> list[Detection]:
        """Detections of a `narrated.sim.View` (uses its ``boxes`` and ``labels``).

        Raises:
            ValueError: the view was rendered without segmentation (it has no boxes to read).
        """
        if getattr(view, "segmentation", None) is None and not getattr(view, "boxes", None):
            raise ValueError("SegmentationDetector needs a view rendered with segmentation=True")
        noise, rng = self.noise, self.rng
        width, height = view.rgb.shape[1], view.rgb.shape[0]
        labels = [view.labels[h] for h in view.boxes]
        found = []
        for handle, box in view.boxes.items():
            x1, y1, x2, y2 = box
            if min(x2 - x1, y2 - y1) < noise.min_pixels or rng.random() < noise.miss_rate:
                continue
            label = view.labels[handle]
            score = 1.0 if noise.score_beta is None else float(rng.beta(*noise.score_beta))
            if len(labels) > 1 and rng.random() < noise.wrong_label_rate:
                label = str(rng.choice([other for other in labels if other != label]))
                score *= 0.7
            if noise.jitter > 0:
                w, h = x2 - x1, y2 - y1
                dx1, dx2 = rng.normal(0, noise.jitter * w, 2)
                dy1, dy2 = rng.normal(0, noise.jitter * h, 2)
                x1, x2 = sorted((float(np.clip(x1 + dx1, 0, width)), float(np.clip(x2 + dx2, 0, width))))
                y1, y2 = sorted((float(np.clip(y1 + dy1, 0, height)), float(np.clip(y2 + dy2, 0, height))))
                if x2 - x1 < 1 or y2 - y1 < 1:
                    continue
            found.append(Detection(label, (float(x1), float(y1), float(x2), float(y2)), score, handle))
        return found


def detect_goal(detector: Any, view: Any, subject: str, object_: str) -> list[Detection]:
    """Run `detector` on `view`; an open-vocabulary one (``detector.open_vocabulary``) is asked for the
    goal's two phrases."""
    if getattr(detector, "open_vocabulary", False):
        return detector(view, queries=[subject, object_])
    return detector(view)


def detections_from_boxes(boxes: list[dict[str, Any]]) -> list[Detection]:
    """Detections from a dataset frame's ``boxes`` column (structs with object_id, label, x1..y2).

    Frames of real videos may carry a ``score`` field; simulated ones are perfect (score 1).
    """
    found = []
    for row in boxes or []:
        box = (float(row["x1"]), float(row["y1"]), float(row["x2"]), float(row["y2"]))
        if not all(math.isfinite(v) for v in box):
            continue
        score = row.get("score")
        found.append(Detection(str(row["label"]), box, 1.0 if score is None else float(score), row.get("object_id")))
    return found
