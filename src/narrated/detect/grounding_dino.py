"""An open-vocabulary detector for real footage: Grounding DINO (Liu et al. 2023) through Hugging Face transformers.

The same seam as OWLv2 (`narrated.detect.owl`, shared code in `narrated.detect.open_vocab`): asked for a
narration's subject and object phrases, each with its catalogue synonyms, and every box labelled with
the phrase it answers. Grounding DINO reads one lower-cased prompt, the texts separated by " . "
("yellow duck . blue bowl . yellow rubber duck ."), and scores every box against every *token* of it;
a box's score for a phrase is its best token probability over the phrase's texts (the phrase and its
synonyms), found back through the tokenizer's character offsets.

Thresholds, as in Grounding DINO's own post-processing (`box_threshold` / `text_threshold`):

* `threshold` (``--detector-threshold``) is the **box** threshold: a box is kept when its best score
  over all the asked phrases reaches it, and that box score is the detection's score (so a
  `PhraseMatcher` with ``min_score=threshold`` accepts every kept box, as for OWLv2).
* `text_threshold` (default 0.25, the authors' default) decides which phrases a kept box is labelled
  with: each phrase whose own score reaches it (possibly several, or none: then the box is dropped).

The authors use a box threshold of 0.35 (0.3 in the Hugging Face example); the shared default of
``--detector-threshold`` (0.1) suits OWLv2's lower scores, so pass ``--detector-threshold 0.35`` here.
Texts that do not fit the model's `max_text_len` (256 tokens) in one prompt are split over several
prompts (phrases first, synonyms after), one forward pass each, their boxes pooled per phrase.

Weights: a Hugging Face model id (default ``IDEA-Research/grounding-dino-tiny``, 172 M parameters,
downloaded into the Hugging Face cache on first use) or a local folder
(``huggingface-cli download IDEA-Research/grounding-dino-tiny --local-dir DIR``).
"""

from __future__ import annotations

import numpy as np

from narrated.config.detect import DEFAULT_THRESHOLD
from narrated.detect.open_vocab import (
    DetectorError,
    OpenVocabularyDetector,
    group_max,
    load_pretrained,
    pick_boxes,
)
from narrated.detect.open_vocab import fetch_hint as _fetch_hint

#: The Grounding DINO checkpoint used when ``--detector grounding-dino`` names no model.
DEFAULT_GROUNDING_DINO = "IDEA-Research/grounding-dino-tiny"
#: The token probability a phrase needs for a kept box to be labelled with it (the authors' default).
DEFAULT_TEXT_THRESHOLD = 0.25


def fetch_hint(model: str | None = DEFAULT_GROUNDING_DINO) -> str:
    """The command that downloads Grounding DINO weights into a folder, and how to use it."""
    return _fetch_hint(model or DEFAULT_GROUNDING_DINO, "grounding-dino", "grounding-dino")


def load_grounding_dino(model: str = DEFAULT_GROUNDING_DINO, device: str = "cpu"):
    """The Grounding DINO processor and model for a model id or a local folder.

    Raises:
        DetectorError: transformers is missing, the folder holds no Grounding DINO model, or the weights
            are not cached and the hub cannot be reached (the message names the download command).
    """
    return load_pretrained(model, ("GroundingDinoProcessor", "GroundingDinoForObjectDetection"), "grounding-dino",
                           "Grounding DINO", fetch_hint, device)


def prompt_of(texts: list[str], group: np.ndarray) -> tuple[str, list[tuple[int, int, int]]]:
    """The prompt for `texts`, in their order, and each text's (start, end, phrase index) in it.

    >>> prompt_of(["Duck", "bowl", "rubber duck"], np.array([0, 1, 0]))
    ('duck . bowl . rubber duck .', [(0, 4, 0), (7, 11, 1), (14, 25, 0)])
    """
    prompt, spans = "", []
    for text, index in zip(texts, group, strict=True):
        text = text.lower()
        spans.append((len(prompt), len(prompt) + len(text), int(index)))
        prompt += f"{text} . "
    return prompt.rstrip(), spans


class GroundingDinoDetector(OpenVocabularyDetector):
    """Grounding DINO behind the `Detector` protocol, asked for the phrases of a narration.

    Args:
        model: a Hugging Face model id or a local folder (default `DEFAULT_GROUNDING_DINO`).
        threshold: the box threshold (see the module docstring).
        text_threshold: the phrase threshold (see the module docstring).
        queries, batch_size, per_query, nms_iou, device: see `OpenVocabularyDetector`.
    """

    name = "grounding-dino"
    default_model = DEFAULT_GROUNDING_DINO

    def __init__(self, model: str | None = None, threshold: float = DEFAULT_THRESHOLD,
                 text_threshold: float = DEFAULT_TEXT_THRESHOLD, **options) -> None:
        if not 0.0 <= text_threshold <= 1.0:
            raise DetectorError(f"the detector text threshold must be in [0, 1], not {text_threshold}")
        super().__init__(model, threshold, **options)
        self.text_threshold = float(text_threshold)

    def _load(self, model: str, device: str):
        return load_grounding_dino(model, device)

    def describe(self) -> dict:
        """`OpenVocabularyDetector.describe` plus the text threshold."""
        return {**super().describe(), "text_threshold": self.text_threshold}

    def prompts(self, texts: list[str], group: np.ndarray) -> list[tuple[str, np.ndarray]]:
        """The prompts asking for `texts` — one, or several when they do not fit the model's `max_text_len`
        tokens (phrases first, synonyms after) — each with the phrase index of its tokens (-1: none).

        Raises:
            DetectorError: one text alone is longer than a prompt.
        """
        length = int(getattr(self.network.config, "max_text_len", 256))
        first = {int(np.flatnonzero(group == g)[0]) for g in set(group.tolist())}  # each phrase's own text
        chunks: list[list[int]] = [[]]
        for i in sorted(range(len(texts)), key=lambda i: i not in first):
            if self._length([texts[i]]) > length:
                raise DetectorError(f"{texts[i]!r} is longer than Grounding DINO's {length}-token prompt")
            if chunks[-1] and self._length([texts[j] for j in chunks[-1] + [i]]) > length:
                chunks.append([])
            chunks[-1].append(i)
        return [self._token_groups([texts[i] for i in chunk], group[chunk], length) for chunk in chunks]

    def _length(self, texts: list[str]) -> int:
        return len(self.processor.tokenizer(prompt_of(texts, np.zeros(len(texts)))[0])["input_ids"])

    def _token_groups(self, texts: list[str], group: np.ndarray, length: int) -> tuple[str, np.ndarray]:
        prompt, spans = prompt_of(texts, group)
        groups = np.full(length, -1)
        for token, (start, end) in enumerate(self.processor.tokenizer(prompt, return_offsets_mapping=True)
                                             ["offset_mapping"]):
            owner = [g for s, e, g in spans if s <= start < e] if end > start else []
            if owner:
                groups[token] = owner[0]
        return prompt, groups

    def _run(self, images: list[np.ndarray], phrases: list[str], texts: list[str], group: np.ndarray):
        import torch

        found = [([], []) for _ in images]  # per image: the boxes and scores of each prompt
        for prompt, groups in self.prompts(texts, group):
            inputs = self.processor(images=images, text=[prompt] * len(images), return_tensors="pt")
            with torch.no_grad():
                output = self.network(**{k: v.to(self.device) for k, v in inputs.items()})
            probabilities = torch.sigmoid(output.logits).cpu().numpy()  # (B, boxes, max_text_len): per token
            centres = output.pred_boxes.cpu().numpy()  # (B, boxes, 4): cx, cy, w, h relative to the image
            for (corners, scores), image, tokens, boxes in zip(found, images, probabilities, centres, strict=True):
                height, width = image.shape[:2]
                box = np.stack([boxes[:, 0] - boxes[:, 2] / 2, boxes[:, 1] - boxes[:, 3] / 2,
                                boxes[:, 0] + boxes[:, 2] / 2, boxes[:, 1] + boxes[:, 3] / 2], axis=1)
                corners.append(np.clip(box * [width, height, width, height], 0, [width, height, width, height]))
                per_phrase = group_max(tokens[:, : groups.size], groups[: tokens.shape[1]], len(phrases))
                best = per_phrase.max(axis=1, keepdims=True)  # the box's score, for the phrases it names only
                scores.append(np.where(per_phrase >= self.text_threshold, best, -1.0))
        return [pick_boxes(phrases, np.concatenate(scores), np.concatenate(corners), self.threshold, self.per_query,
                           self.nms_iou) for corners, scores in found]
