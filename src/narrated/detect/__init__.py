"""Object detectors behind one protocol, and name <-> category matching.

``detect(view) -> list[Detection(label, box, score)]``: `SegmentationDetector` for simulator renders
(with an optional noise model), `FasterRCNNDetector` for real videos (optional torchvision), and
`PhraseMatcher` to find the detections an utterance's subject and object refer to.
"""

from narrated.detect.base import Detection, Detector, NoiseModel, SegmentationDetector, detections_from_boxes
from narrated.detect.matching import PhraseMatcher, embeddings_available, match_goal, read_phrase

__all__ = [
    "Detection",
    "Detector",
    "NoiseModel",
    "PhraseMatcher",
    "SegmentationDetector",
    "detections_from_boxes",
    "embeddings_available",
    "match_goal",
    "read_phrase",
]
