"""The config of `narrated detect` (`narrated.detect.command`), and the detection defaults `narrated ingest`
shares."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

#: Detection score below which OWLv2 detections are dropped (its scores are uncalibrated and low:
#: the authors' demo uses 0.1).
DEFAULT_THRESHOLD = 0.1
#: Default spacing of the extra frames detected inside each demonstration.
DEFAULT_STRIDE = 5


@dataclass(frozen=True)
class Config:
    """Detect the narrated objects in the frames of an ingested video dataset."""

    data: Path
    """The dataset folder written by `narrated ingest`."""
    detector: str = "owlv2"
    """"owlv2" (google/owlv2-base-patch16-ensemble from the Hugging Face cache or hub), "grounding-dino"
    (IDEA-Research/grounding-dino-tiny), or either as KIND:MODEL, MODEL a hub id or a local folder
    (huggingface-cli download MODEL --local-dir DIR)."""
    detector_threshold: float = DEFAULT_THRESHOLD
    """Detections scoring below this are dropped; a frame whose subject or object has none is not used
    (Grounding DINO: the box threshold; its authors use 0.35)."""
    stride: int = DEFAULT_STRIDE
    """Also detect every this-many-th frame of each demonstration (for `narrated plot`); 1: all frames."""
    k: int = 3
    """First/last frames per demonstration to detect (use the same --k for `narrated finetune`)."""
    batch_size: int = 8
    """Frames per detector forward pass."""
    device: str = "cpu"
    """Torch device of the detector ("cuda" on a GPU machine)."""

    def validate(self) -> None:
        """Checks the CLI runs before work starts (a bad --device would fail only once the weights load)."""
        import re

        from narrated.errors import ConfigError

        if not re.fullmatch(r"cpu|mps|cuda(:\d+)?", self.device):
            raise ConfigError(f"--device {self.device!r} is not a torch device; use cpu, cuda, cuda:N or mps")
