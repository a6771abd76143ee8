"""`narrated detect`: fill the boxes of an ingested dataset with an open-vocabulary detector (OWLv2).

``narrated detect --data DIR --detector owlv2[:MODEL]`` runs the detector on the frames the reward
needs (first/last `k` of each demonstration and every `stride`-th frame inside it; see
`narrated.detect.video`) and rewrites the frame tables in place, each file atomically.
``narrated ingest ... --detector`` does the same while ingesting.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from narrated.detect.owl import DEFAULT_THRESHOLD
from narrated.detect.video import DEFAULT_STRIDE


@dataclass(frozen=True)
class Config:
    """Detect the narrated objects in the frames of an ingested video dataset."""

    data: Path
    """The dataset folder written by `narrated ingest`."""
    detector: str = "owlv2"
    """"owlv2" (google/owlv2-base-patch16-ensemble from the Hugging Face cache or hub) or "owlv2:MODEL",
    MODEL a hub id or a local folder (huggingface-cli download MODEL --local-dir DIR)."""
    detector_threshold: float = DEFAULT_THRESHOLD
    """Detections scoring below this are dropped; a frame whose subject or object has none is not used."""
    stride: int = DEFAULT_STRIDE
    """Also detect every this-many-th frame of each demonstration (for `narrated plot`); 1: all frames."""
    k: int = 3
    """First/last frames per demonstration to detect (use the same --k for `narrated finetune`)."""
    batch_size: int = 8
    """Frames per detector forward pass."""
    device: str = "cpu"
    """Torch device of the detector ("cuda" on a GPU machine)."""


def run(config: Config) -> None:
    """Detect, rewrite the frame tables, print a summary; bad input exits with one line."""
    import time

    from narrated.demos.format import DatasetError
    from narrated.detect.owl import build_detector
    from narrated.detect.video import detect_dataset

    started = time.perf_counter()
    try:
        detector = build_detector(config.detector, config.detector_threshold, config.batch_size, config.device)
        summary = detect_dataset(config.data, detector, config.k, config.stride)
    except DatasetError as error:
        raise SystemExit(f"narrated detect: error: {error}") from None
    print(summary_line(summary, time.perf_counter() - started))


def summary_line(summary: dict, seconds: float | None = None) -> str:
    """The detection summary: frames, detector, demonstrations without detections (one line each)."""
    described = summary["detector"]
    took = f" in {seconds:.1f} s" if seconds is not None else ""
    lines = [f"detected {summary['frames']} frames with {described['name']} ({described['model']}, threshold "
             f"{described['threshold']:g}){took}; {summary['demos'] - len(summary['missing'])} of {summary['demos']} "
             "demonstrations have their subject and object detected in their first and last frames"]
    return "\n".join(lines + [f"warning: {line}" for line in summary["missing"]])
