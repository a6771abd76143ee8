"""An open-vocabulary detector for real footage: OWLv2 (Minderer et al. 2023) through Hugging Face transformers.

A narration names the objects it moves, so the detector is asked for exactly those names: the text
queries are the utterance's subject and object phrases ("yellow duck", "blue bowl"), each with the
catalogue's synonyms where the catalogue knows the object (`narrated.sim.assets.lookup`: "rubber duck",
"duckie", ... with the same colour). Every detection is labelled with the *phrase* it was asked for, so
`narrated.detect.PhraseMatcher` matches it back (by catalogue name, or as the same phrase).

Detections scoring below `threshold` are dropped; a frame where the subject or the object has no
detection left is discarded by the matcher, as in the paper. Frames are run in batches.

Weights: a Hugging Face model id (default ``google/owlv2-base-patch16-ensemble``, downloaded into the
Hugging Face cache on first use) or a local folder holding ``config.json``, the weights and the
processor files (``huggingface-cli download google/owlv2-base-patch16-ensemble --local-dir DIR``).
Needs ``transformers`` (the ``detect`` extra); nothing heavy is imported until a detector is built.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from narrated.config.detect import DEFAULT_THRESHOLD
from narrated.demos.format import DatasetError
from narrated.detect.base import Detection

#: The OWLv2 checkpoint used when ``--detector owlv2`` names no model (about 155 M parameters, 620 MB).
DEFAULT_OWLV2 = "google/owlv2-base-patch16-ensemble"


_WEIGHT_FILES = ("model.safetensors", "model.safetensors.index.json", "pytorch_model.bin")


class DetectorError(DatasetError):
    """The detector cannot be built or run on this input; the message says what to do."""


def fetch_hint(model: str = DEFAULT_OWLV2) -> str:
    """The command that downloads OWLv2 weights into a folder, and how to use it."""
    return (f"download them on a machine with internet: huggingface-cli download {model} --local-dir owlv2, "
            "then pass --detector owlv2:owlv2 (the folder)")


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


def _require_transformers():
    try:
        import transformers
    except ImportError as error:
        raise DetectorError("the OWLv2 detector needs transformers: pip install 'narrated[detect]'") from error
    return transformers


def _check_folder(path: Path, model: str) -> None:
    if not path.is_dir():
        raise DetectorError(f"{path}: no such model folder; {fetch_hint()}")
    missing = [] if (path / "config.json").is_file() else ["config.json"]
    if not any((path / name).is_file() for name in _WEIGHT_FILES):
        missing.append("model.safetensors")
    if not (path / "preprocessor_config.json").is_file() and not (path / "processor_config.json").is_file():
        missing.append("preprocessor_config.json")
    if missing:
        raise DetectorError(f"{path}: not an OWLv2 model folder (no {', '.join(missing)}); {fetch_hint()}")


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


def load_owlv2(model: str = DEFAULT_OWLV2, device: str = "cpu"):
    """The OWLv2 processor and model for a model id or a local folder.

    Raises:
        DetectorError: transformers is missing, the folder holds no OWLv2 model, or the weights are not
            cached and the hub cannot be reached (the message names the download command).
    """
    transformers = _require_transformers()
    path = Path(model).expanduser()
    # A hub id is "organisation/name"; anything that exists, or looks like a path, is a folder.
    local = path.exists() or model.startswith((".", "~", os.sep)) or model.count("/") != 1
    if local:
        _check_folder(path, model)
    source = str(path) if local else model
    try:
        try:  # the Hugging Face cache (or the folder) first, without touching the network
            processor = transformers.Owlv2Processor.from_pretrained(source, local_files_only=True)
            network = transformers.Owlv2ForObjectDetection.from_pretrained(source, local_files_only=True)
        except OSError:
            if local:
                raise
            if not hub_reachable():
                raise DetectorError(f"cannot load OWLv2 weights {model!r}: they are not in the Hugging Face cache "
                                    f"and the hub cannot be reached; {fetch_hint(model)}") from None
            processor = transformers.Owlv2Processor.from_pretrained(source)
            network = transformers.Owlv2ForObjectDetection.from_pretrained(source)
    except (OSError, ValueError, KeyError) as error:  # hub errors are OSErrors; a wrong model type ValueError
        detail = str(error).strip().splitlines()[0][:200] if str(error).strip() else type(error).__name__
        raise DetectorError(f"cannot load OWLv2 weights from {source}: {detail}; {fetch_hint()}") from error
    if getattr(network.config, "model_type", "") != "owlv2":
        raise DetectorError(f"{source}: holds a {network.config.model_type!r} model, not OWLv2; {fetch_hint()}")
    return processor, network.eval().to(device)


class OWLv2Detector:
    """OWLv2 behind the `Detector` protocol, asked for the phrases of a narration.

    Args:
        model: a Hugging Face model id or a local folder (see the module docstring).
        threshold: detections scoring below this are dropped.
        queries: phrases asked for when a call gives none (e.g. the objects of a scene).
        batch_size: frames per forward pass.
        per_query: at most this many boxes per phrase and frame (after non-maximum suppression).
        nms_iou: boxes of the same phrase overlapping a better one by more than this are dropped.
        device: torch device.
    """

    name = "owlv2"
    open_vocabulary = True

    def __init__(self, model: str = DEFAULT_OWLV2, threshold: float = DEFAULT_THRESHOLD,
                 queries: Sequence[str] = (), batch_size: int = 8, per_query: int = 3, nms_iou: float = 0.5,
                 device: str = "cpu") -> None:
        if not 0.0 <= threshold <= 1.0:
            raise DetectorError(f"the detector threshold must be in [0, 1], not {threshold}")
        if batch_size < 1:
            raise DetectorError(f"the detector batch size must be at least 1, not {batch_size}")
        self.model_name = model
        self.processor, self.network = load_owlv2(model, device)
        self.threshold, self.queries = float(threshold), tuple(queries)
        self.batch_size, self.per_query, self.nms_iou, self.device = batch_size, per_query, nms_iou, device
        self.min_score = self.threshold  # what a PhraseMatcher should accept of this detector's output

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
            found += self._run(list(images[start:start + self.batch_size]), phrases, texts, np.array(group))
        return found

    def _run(self, images: list[np.ndarray], phrases: list[str], texts: list[str], group: np.ndarray):
        import torch

        for image in images:
            if image.ndim != 3 or image.shape[2] != 3 or image.dtype != np.uint8:
                raise DetectorError(f"images must be (H, W, 3) uint8 arrays, not {image.dtype} {image.shape}")
        inputs = self.processor(text=[texts] * len(images), images=images, return_tensors="pt", truncation=True)
        with torch.no_grad():
            output = self.network(**{k: v.to(self.device) for k, v in inputs.items()})
        probabilities = torch.sigmoid(output.logits).cpu().numpy()  # (B, boxes, texts)
        centres = output.pred_boxes.cpu().numpy()  # (B, boxes, 4): cx, cy, w, h of the padded square
        results = []
        for image, scores, boxes in zip(images, probabilities, centres, strict=True):
            height, width = image.shape[:2]
            side = max(height, width)  # OWLv2 pads to a square at the bottom right
            corners = np.stack([boxes[:, 0] - boxes[:, 2] / 2, boxes[:, 1] - boxes[:, 3] / 2,
                                boxes[:, 0] + boxes[:, 2] / 2, boxes[:, 1] + boxes[:, 3] / 2], axis=1) * side
            corners = np.clip(corners, 0, [width, height, width, height])
            results.append(self._per_phrase(phrases, scores, corners, group))
        return results

    def _per_phrase(self, phrases: list[str], scores: np.ndarray, corners: np.ndarray, group: np.ndarray):
        valid = (corners[:, 2] - corners[:, 0] >= 1) & (corners[:, 3] - corners[:, 1] >= 1)
        found = []
        for index, phrase in enumerate(phrases):
            best = scores[:, group == index].max(axis=1)
            keep = np.flatnonzero(valid & (best >= self.threshold))
            if keep.size == 0:
                continue
            chosen = nms(corners[keep], best[keep], self.nms_iou)[: self.per_query]
            for i in chosen:
                box = tuple(float(v) for v in corners[keep[i]])
                found.append(Detection(phrase, box, float(best[keep[i]])))
        return found


def parse_detector(spec: str) -> tuple[str, str]:
    """``"owlv2"`` / ``"owlv2:MODEL"`` -> (kind, model id or folder).

    Raises:
        DetectorError: an unknown detector kind.
    """
    kind, _, model = spec.partition(":")
    kind = kind.strip().lower()
    if kind != "owlv2":
        raise DetectorError(f"unknown detector {spec!r}; use owlv2 or owlv2:MODEL_ID_OR_FOLDER")
    return kind, model.strip() or DEFAULT_OWLV2


def build_detector(spec: str, threshold: float = DEFAULT_THRESHOLD, batch_size: int = 8,
                   device: str = "cpu") -> OWLv2Detector:
    """The open-vocabulary detector a ``--detector`` option names."""
    _, model = parse_detector(spec)
    return OWLv2Detector(model, threshold=threshold, batch_size=batch_size, device=device)
