"""A Faster R-CNN detector for real videos, from a local checkpoint in torchvision's format.

Optional: needs torchvision (not a dependency of narrated). Nothing is downloaded: the checkpoint is a
local ``.pth`` state dict of ``torchvision.models.detection.fasterrcnn_resnet50_fpn`` (for example the
COCO weights saved once with ``torch.save(model.state_dict(), path)``), loaded with
``weights_only=True`` (no unpickling of code).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from narrated.detect.base import Detection

#: COCO category names in torchvision's order (index 0 is the background; "N/A" are unused ids).
COCO_CATEGORIES: tuple[str, ...] = (
    "__background__", "person", "bicycle", "car", "motorcycle", "airplane", "bus", "train", "truck", "boat",
    "traffic light", "fire hydrant", "N/A", "stop sign", "parking meter", "bench", "bird", "cat", "dog",
    "horse", "sheep", "cow", "elephant", "bear", "zebra", "giraffe", "N/A", "backpack", "umbrella", "N/A",
    "N/A", "handbag", "tie", "suitcase", "frisbee", "skis", "snowboard", "sports ball", "kite",
    "baseball bat", "baseball glove", "skateboard", "surfboard", "tennis racket", "bottle", "N/A",
    "wine glass", "cup", "fork", "knife", "spoon", "bowl", "banana", "apple", "sandwich", "orange",
    "broccoli", "carrot", "hot dog", "pizza", "donut", "cake", "chair", "couch", "potted plant", "bed",
    "N/A", "dining table", "N/A", "N/A", "toilet", "N/A", "tv", "laptop", "mouse", "remote", "keyboard",
    "cell phone", "microwave", "oven", "toaster", "sink", "refrigerator", "N/A", "book", "clock", "vase",
    "scissors", "teddy bear", "hair drier", "toothbrush",
)


def torchvision_available() -> bool:
    """Whether torchvision is installed."""
    try:
        import torchvision  # noqa: F401
    except ImportError:
        return False
    return True


class FasterRCNNDetector:
    """torchvision's Faster R-CNN (ResNet-50 FPN) behind the `Detector` protocol.

    Args:
        checkpoint: a local state-dict file (``.pth``) of ``fasterrcnn_resnet50_fpn``.
        categories: names of the classes, index-aligned with the checkpoint's head (COCO by default).
        min_score: detections below this score are dropped.
        device: torch device.

    Raises:
        ImportError: torchvision is not installed.
        FileNotFoundError: no checkpoint at that path.
        ValueError: the file is not a Faster R-CNN state dict for `categories`.
    """

    def __init__(
        self,
        checkpoint: str | Path,
        categories: Sequence[str] = COCO_CATEGORIES,
        min_score: float = 0.5,
        device: str = "cpu",
    ) -> None:
        if not torchvision_available():
            raise ImportError("FasterRCNNDetector needs torchvision: pip install torchvision (matching your torch)")
        import torch
        from torchvision.models.detection import fasterrcnn_resnet50_fpn

        path = Path(checkpoint)
        if not path.is_file():
            raise FileNotFoundError(f"no Faster R-CNN checkpoint at {path}")
        state = torch.load(path, map_location="cpu", weights_only=True)
        model = fasterrcnn_resnet50_fpn(weights=None, weights_backbone=None, num_classes=len(categories))
        try:
            model.load_state_dict(state)
        except RuntimeError as error:
            raise ValueError(f"{path} is not a fasterrcnn_resnet50_fpn state dict with {len(categories)} "
                             f"classes: {error}") from error
        self.model = model.eval().to(device)
        self.categories = tuple(categories)
        self.min_score = min_score
        self.device = device

    def __call__(self, view: Any) -> list[Detection]:
        """Detect objects in ``view.rgb`` (or in `view` itself, an (H, W, 3) uint8 array)."""
        import torch

        rgb = np.asarray(getattr(view, "rgb", view))
        image = torch.from_numpy(rgb).permute(2, 0, 1).float().div(255).to(self.device)
        with torch.no_grad():
            output = self.model([image])[0]
        found = []
        for box, label, score in zip(output["boxes"].tolist(), output["labels"].tolist(), output["scores"].tolist(),
                                     strict=True):
            if score >= self.min_score:
                x1, y1, x2, y2 = (float(v) for v in box)
                found.append(Detection(self.categories[label], (x1, y1, x2, y2), float(score)))
        return found
