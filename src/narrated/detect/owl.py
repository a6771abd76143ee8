"""An open-vocabulary detector for real footage: OWLv2 (Minderer et al. 2023) through Hugging Face transformers.

A narration names the objects it moves, so the detector is asked for exactly those names: the text
queries are the utterance's subject and object phrases ("yellow duck", "blue bowl"), each with the
catalogue's synonyms where the catalogue knows the object (`narrated.sim.assets.lookup`: "rubber duck",
"duckie", ... with the same colour). Every detection is labelled with the *phrase* it was asked for, so
`narrated.detect.PhraseMatcher` matches it back (by catalogue name, or as the same phrase).

Detections scoring below `threshold` are dropped; a frame where the subject or the object has no
detection left is discarded by the matcher, as in the paper. Frames are run in batches. What OWLv2
shares with Grounding DINO (`narrated.detect.grounding_dino`) is in `narrated.detect.open_vocab`, whose
public names are importable from here too.

Weights: a Hugging Face model id (default ``google/owlv2-base-patch16-ensemble``, downloaded into the
Hugging Face cache on first use) or a local folder holding ``config.json``, the weights and the
processor files (``huggingface-cli download google/owlv2-base-patch16-ensemble --local-dir DIR``).
Needs ``transformers`` (the ``detect`` extra); nothing heavy is imported until a detector is built.
"""

from __future__ import annotations

import numpy as np

from narrated.detect.open_vocab import (  # noqa: F401 - re-exported: the names owl.py always had
    DetectorError,
    OpenVocabularyDetector,
    build_detector,
    group_max,
    hub_reachable,
    load_pretrained,
    nms,
    parse_detector,
    pick_boxes,
    query_texts,
)
from narrated.detect.open_vocab import fetch_hint as _fetch_hint

#: The OWLv2 checkpoint used when ``--detector owlv2`` names no model (about 155 M parameters, 620 MB).
DEFAULT_OWLV2 = "google/owlv2-base-patch16-ensemble"


def fetch_hint(model: str | None = DEFAULT_OWLV2) -> str:
    """The command that downloads OWLv2 weights into a folder, and how to use it."""
    return _fetch_hint(model or DEFAULT_OWLV2, "owlv2", "owlv2")


def load_owlv2(model: str = DEFAULT_OWLV2, device: str = "cpu"):
    """The OWLv2 processor and model for a model id or a local folder.

    Raises:
        DetectorError: transformers is missing, the folder holds no OWLv2 model, or the weights are not
            cached and the hub cannot be reached (the message names the download command).
    """
    return load_pretrained(model, ("Owlv2Processor", "Owlv2ForObjectDetection"), "owlv2", "OWLv2", fetch_hint,
                           device)


class OWLv2Detector(OpenVocabularyDetector):
    """OWLv2 behind the `Detector` protocol, asked for the phrases of a narration.

    Args:
        model: a Hugging Face model id or a local folder (see the module docstring; default `DEFAULT_OWLV2`).
        threshold: detections scoring below this are dropped (a box's score for a phrase is its best
            score over the phrase and its synonyms).
        queries, batch_size, per_query, nms_iou, device: see `OpenVocabularyDetector`.
    """

    name = "owlv2"
    default_model = DEFAULT_OWLV2

    def _load(self, model: str, device: str):
        return load_owlv2(model, device)

    def _run(self, images: list[np.ndarray], phrases: list[str], texts: list[str], group: np.ndarray):
        import torch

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
            results.append(pick_boxes(phrases, group_max(scores, group, len(phrases)), corners, self.threshold,
                                      self.per_query, self.nms_iou))
        return results
