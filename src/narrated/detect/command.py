"""`narrated detect`: fill the boxes of an ingested dataset with an open-vocabulary detector (OWLv2, Grounding DINO).

``narrated detect --data DIR --detector owlv2[:MODEL]`` (or ``grounding-dino[:MODEL]``) runs the detector
on the frames the reward needs (first/last `k` of each demonstration and every `stride`-th frame inside
it; see `narrated.detect.video`) and rewrites the frame tables in place, each file atomically.
``narrated ingest ... --detector`` does the same while ingesting.
"""

from __future__ import annotations

import time

from narrated.config.detect import Config
from narrated.demos.format import DatasetError
from narrated.detect.owl import build_detector
from narrated.detect.video import detect_dataset


def run(config: Config) -> None:
    """Detect, rewrite the frame tables, print a summary; bad input exits with one line."""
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
