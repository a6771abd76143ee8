"""What the open-vocabulary detectors (`narrated.detect.owl`, `narrated.detect.grounding_dino`) share.

Both are asked for the phrases of a narration, each with its catalogue synonyms (`query_texts`); both
label every box with the *phrase* it answers (so `narrated.detect.PhraseMatcher` finds it back), drop
boxes scoring below a threshold, keep the best few boxes per phrase after non-maximum suppression
(`pick_boxes`), run frames in batches (`OpenVocabularyDetector.detect_batch`), and load weights from a
Hugging Face model id or a local folder with a one-line error naming the download when they are absent
(`load_pretrained`). ``--detector KIND[:MODEL]`` is read by `parse_detector` and built by `build_detector`.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from narrated.config.detect import DEFAULT_THRESHOLD
from narrated.demos.format import DatasetError
from narrated.detect.base import Detection

_WEIGHT_FILES = ("model.safetensors", "model.safetensors.index.json", "pytorch_model.bin")


class DetectorError(DatasetError):
    """The detector cannot be built or run on this input; the message says what to do."""


def fetch_hint(model: str, kind: str, folder: str) -> str:
    """The command that downloads a detector's weights into a folder, and how to use it."""
    return (f"download them on a machine with internet: huggingface-cli download {model} --local-dir {folder}, "
            f"then pass --detector {kind}:{folder} (the folder)")


def query_texts(phrase: str) -> list[str]:
    """The texts asked for one phrase: the phrase, then its catalogue synonyms with the same colour.

    >>> query_texts("yellow duck")[:3]
    ['yellow duck', 'yellow rubber duck', 'yellow duckie']
    """
    from narrated.detect.matching import read_phrase

    phrase = " ".join(phrase.split())
    info = read_phrase(phrase)
    texts = [phrase]
    if info.spec is not None:
        prefix = f"{info.color} " if info.color else ""
        texts += [f"{prefix}{name}" for name in info.spec.names]
    return list(dict.fromkeys(texts))


def nms(boxes: np.ndarray, scores: np.ndarray, iou: float) -> list[int]:
    """Greedy non-maximum suppression: indices of the kept boxes, best score first."""
    order = list(np.argsort(-scores))
    keep: list[int] = []
    area = (boxes[:, 2] - boxes[:, 0]) * (boxes[:, 3] - boxes[:, 1])
    while order:
        best = order.pop(0)
        keep.append(int(best))
        if not order:
            break
        rest = np.array(order)
        x1 = np.maximum(boxes[best, 0], boxes[rest, 0])
        y1 = np.maximum(boxes[best, 1], boxes[rest, 1])
        x2 = np.minimum(boxes[best, 2], boxes[rest, 2])
        y2 = np.minimum(boxes[best, 3], boxes[rest, 3])
        inter = np.clip(x2 - x1, 0, None) * np.clip(y2 - y1, 0, None)
        overlap = inter / np.maximum(area[best] + area[rest] - inter, 1e-9)
        order = [int(i) for i, o in zip(rest, overlap, strict=True) if o <= iou]
    return keep


def group_max(scores: np.ndarray, group: np.ndarray, count: int) -> np.ndarray:
    """(boxes, columns) scores -> (boxes, count): per box, the best column of each group (0 for none).

    Columns whose group is negative (separators, special tokens) count for no group.
    """
    best = np.zeros((scores.shape[0], count), dtype=np.float64)
    for index in range(count):
        if np.any(group == index):
            best[:, index] = scores[:, group == index].max(axis=1)
    return best


def pick_boxes(phrases: Sequence[str], scores: np.ndarray, corners: np.ndarray, threshold: float,
               per_query: int, nms_iou: float) -> list[Detection]:
    """The detections of one image: per phrase, the boxes scoring >= `threshold`, at most `per_query`
    after non-maximum suppression, each labelled with the phrase.

    Args:
        scores: (boxes, phrases), the score of each box for each phrase (below `threshold`: not that phrase).
        corners: (boxes, 4) ``x1, y1, x2, y2`` in pixels; boxes under a pixel wide or high are ignored.
    """
    valid = (corners[:, 2] - corners[:, 0] >= 1) & (corners[:, 3] - corners[:, 1] >= 1)
    found = []
    for index, phrase in enumerate(phrases):
        best = scores[:, index]
        keep = np.flatnonzero(valid & (best >= threshold))
        if keep.size == 0:
            continue
        for i in nms(corners[keep], best[keep], nms_iou)[:per_query]:
            x1, y1, x2, y2 = (float(v) for v in corners[keep[i]])
            found.append(Detection(phrase, (x1, y1, x2, y2), float(best[keep[i]])))
    return found


def require_transformers(name: str):
    """The transformers module, or a one-line error naming the extra to install."""
    try:
        import transformers
    except ImportError as error:
        raise DetectorError(f"the {name} detector needs transformers: pip install 'narrated[detect]'") from error
    return transformers


def check_folder(path: Path, name: str, hint: str) -> None:
    """Raise a one-line `DetectorError` unless `path` holds a config, weights and processor files."""
    if not path.is_dir():
        raise DetectorError(f"{path}: no such model folder; {hint}")
    missing = [] if (path / "config.json").is_file() else ["config.json"]
    if not any((path / file).is_file() for file in _WEIGHT_FILES):
        missing.append("model.safetensors")
    if not (path / "preprocessor_config.json").is_file() and not (path / "processor_config.json").is_file():
        missing.append("preprocessor_config.json")
    if missing:
        raise DetectorError(f"{path}: not an {name} model folder (no {', '.join(missing)}); {hint}")


def hub_reachable(timeout: float = 3.0) -> bool:
    """Whether the Hugging Face hub answers a TCP connection (False at once when HF_HUB_OFFLINE is set)."""
    import socket
    from urllib.parse import urlparse

    if os.environ.get("HF_HUB_OFFLINE", "0") not in ("", "0", "false", "False"):
        return False
    from huggingface_hub import constants

    url = urlparse(constants.ENDPOINT)
    try:
        with socket.create_connection((url.hostname, url.port or 443), timeout=timeout):
            return True
    except OSError:
        return False


def load_pretrained(model: str, classes: tuple[str, str], model_type: str, name: str,
                    hint: Callable[[str | None], str], device: str = "cpu"):
    """The processor and model (``transformers`` class names `classes`) for a model id or a local folder.

    Raises:
        DetectorError: transformers is missing, the folder holds no such model, or the weights are not
            cached and the hub cannot be reached (the message names the download command, ``hint(model)``;
            ``hint(None)`` names the default model).
    """
    transformers = require_transformers(name)
    processor_class, model_class = (getattr(transformers, c) for c in classes)
    path = Path(model).expanduser()
    # A hub id is "organisation/name"; anything that exists, or looks like a path, is a folder.
    local = path.exists() or model.startswith((".", "~", os.sep)) or model.count("/") != 1
    default_hint = hint(None if local else model)  # a folder: name the default model to download
    if local:
        check_folder(path, name, default_hint)
    source = str(path) if local else model
    try:
        try:  # the Hugging Face cache (or the folder) first, without touching the network
            processor = processor_class.from_pretrained(source, local_files_only=True)
            network = model_class.from_pretrained(source, local_files_only=True)
        except OSError:
            if local:
                raise
            if not hub_reachable():
                raise DetectorError(f"cannot load {name} weights {model!r}: they are not in the Hugging Face cache "
                                    f"and the hub cannot be reached; {default_hint}") from None
            processor = processor_class.from_pretrained(source)
            network = model_class.from_pretrained(source)
    except (OSError, ValueError, KeyError) as error:  # hub errors are OSErrors; a wrong model type ValueError
        detail = str(error).strip().splitlines()[0][:200] if str(error).strip() else type(error).__name__
        raise DetectorError(f"cannot load {name} weights from {source}: {detail}; {default_hint}") from error
    if getattr(network.config, "model_type", "") != model_type:
        raise DetectorError(f"{source}: holds a {network.config.model_type!r} model, not {name}; {default_hint}")
    return processor, network.eval().to(device)


class OpenVocabularyDetector:
    """The `Detector` protocol for a detector asked for phrases; subclasses load a model and run a batch.

    Args:
        model: a Hugging Face model id or a local folder (default: the class's `default_model`).
        threshold: detections scoring below this are dropped.
        queries: phrases asked for when a call gives none (e.g. the objects of a scene).
        batch_size: frames per forward pass.
        per_query: at most this many boxes per phrase and frame (after non-maximum suppression).
        nms_iou: boxes of the same phrase overlapping a better one by more than this are dropped.
        device: torch device.
    """

    name = "open-vocabulary"
    default_model = ""
    open_vocabulary = True

    def __init__(self, model: str | None = None, threshold: float = DEFAULT_THRESHOLD, queries: Sequence[str] = (),
                 batch_size: int = 8, per_query: int = 3, nms_iou: float = 0.5, device: str = "cpu") -> None:
        if not 0.0 <= threshold <= 1.0:
            raise DetectorError(f"the detector threshold must be in [0, 1], not {threshold}")
        if batch_size < 1:
            raise DetectorError(f"the detector batch size must be at least 1, not {batch_size}")
        self.model_name = model = model or self.default_model
        self.processor, self.network = self._load(model, device)
        self.threshold, self.queries = float(threshold), tuple(queries)
        self.batch_size, self.per_query, self.nms_iou, self.device = batch_size, per_query, nms_iou, device
        self.min_score = self.threshold  # what a PhraseMatcher should accept of this detector's output

    def _load(self, model: str, device: str):  # pragma: no cover - every subclass loads its own
        raise NotImplementedError

    def _run(self, images: list[np.ndarray], phrases: list[str], texts: list[str],
             group: np.ndarray) -> list[list[Detection]]:  # pragma: no cover
        raise NotImplementedError

    def describe(self) -> dict[str, Any]:
        """Name, model, revision and library version, for ``meta/info.json``."""
        import transformers

        return {
            "name": self.name,
            "model": Path(self.model_name).name if Path(self.model_name).exists() else self.model_name,
            "revision": getattr(self.network.config, "_commit_hash", None),
            "parameters": int(sum(p.numel() for p in self.network.parameters())),
            "transformers": transformers.__version__,
            "threshold": self.threshold,
        }

    def __call__(self, view: Any, queries: Sequence[str] | None = None) -> list[Detection]:
        """Detections of the phrases `queries` (default: `self.queries`) in one image or view.

        Args:
            view: an (H, W, 3) uint8 array, or anything with such an ``rgb`` attribute.
            queries: the phrases to look for.
        """
        return self.detect_batch([np.asarray(getattr(view, "rgb", view))], queries)[0]

    def detect_batch(self, images: Sequence[np.ndarray], queries: Sequence[str] | None = None) -> list[list[Detection]]:
        """Detections of the same phrases in each of several images, `batch_size` images per pass.

        Raises:
            DetectorError: no phrases to look for, or an image that is not (H, W, 3) uint8.
        """
        phrases = list(dict.fromkeys(" ".join(q.split()) for q in (self.queries if queries is None else queries)))
        phrases = [p for p in phrases if p]
        if not phrases:
            raise DetectorError("the open-vocabulary detector needs phrases to look for (the goal's objects)")
        texts, group = [], []
        for index, phrase in enumerate(phrases):
            for text in query_texts(phrase):
                texts.append(text)
                group.append(index)
        found: list[list[Detection]] = []
        for start in range(0, len(images), self.batch_size):
            batch = list(images[start:start + self.batch_size])
            for image in batch:
                if image.ndim != 3 or image.shape[2] != 3 or image.dtype != np.uint8:
                    raise DetectorError(f"images must be (H, W, 3) uint8 arrays, not {image.dtype} {image.shape}")
            found += self._run(batch, phrases, texts, np.array(group))
        return found


#: ``--detector`` kinds: the module and class that build each, and the model used when none is named.
KINDS = {
    "owlv2": ("narrated.detect.owl", "OWLv2Detector", "google/owlv2-base-patch16-ensemble"),
    "grounding-dino": ("narrated.detect.grounding_dino", "GroundingDinoDetector", "IDEA-Research/grounding-dino-tiny"),
}


def parse_detector(spec: str) -> tuple[str, str]:
    """``"owlv2"`` / ``"owlv2:MODEL"`` / ``"grounding-dino[:MODEL]"`` -> (kind, model id or folder).

    Raises:
        DetectorError: an unknown detector kind.
    """
    kind, _, model = spec.partition(":")
    kind = kind.strip().lower().replace("_", "-")
    if kind not in KINDS:
        raise DetectorError(f"unknown detector {spec!r}; use owlv2[:MODEL_ID_OR_FOLDER] or "
                            "grounding-dino[:MODEL_ID_OR_FOLDER]")
    return kind, model.strip() or KINDS[kind][2]


def build_detector(spec: str, threshold: float = DEFAULT_THRESHOLD, batch_size: int = 8,
                   device: str = "cpu") -> OpenVocabularyDetector:
    """The open-vocabulary detector a ``--detector`` option names."""
    import importlib

    kind, model = parse_detector(spec)
    module, name, _ = KINDS[kind]
    detector_class = getattr(importlib.import_module(module), name)
    return detector_class(model, threshold=threshold, batch_size=batch_size, device=device)
