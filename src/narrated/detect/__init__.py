"""Object detectors behind one protocol, and name <-> category matching.

``detect(view) -> list[Detection(label, box, score)]``: `SegmentationDetector` for simulator renders
(with an optional noise model), `FasterRCNNDetector` for real videos (optional torchvision), and
`OWLv2Detector` (`narrated.detect.owl`) and `GroundingDinoDetector` (`narrated.detect.grounding_dino`),
open-vocabulary detectors (optional transformers; shared code in `narrated.detect.open_vocab`) asked for
the narration's phrases, for real footage (`narrated.detect.video` fills an ingested dataset's boxes), and
`PhraseMatcher` to find the detections an utterance's subject and object refer to.
"""

from narrated.detect.base import (
    Detection,
    Detector,
    NoiseModel,
    SegmentationDetector,
    detect_goal,
    detections_from_boxes,
)
from narrated.detect.matching import PhraseMatcher, embeddings_available, match_goal, read_phrase
from narrated.detect.video import matcher_for_dataset

__all__ = [
    "Detection",
    "Detector",
    "NoiseModel",
    "PhraseMatcher",
    "SegmentationDetector",
    "detect_goal",
    "detections_from_boxes",
    "embeddings_available",
    "match_goal",
    "matcher_for_dataset",
    "read_phrase",
]
