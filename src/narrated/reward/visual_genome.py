"""Load spatial relationships from a Visual Genome folder (``relationships.json`` + ``image_data.json``).

Predicates that name one of our relations (by the phrase tables of `narrated.language.relations`,
e.g. "ON", "sitting on", "to left of") become rows; others are skipped. Boxes are rescaled from each
image's size to a common 128 x 128 frame, which leaves the normalised spatial features unchanged.
Captions are "<subject> <predicate> <object>", as in the paper's referential-expression pretraining.
"""

from __future__ import annotations

import json
from pathlib import Path

from narrated.reward.scenes import BoxExamples

FRAME = (128, 128)
_FILLERS = {"is", "are", "sitting", "standing", "lying", "placed", "kept", "hanging", "located"}


def predicate_relation(predicate: str) -> str | None:
    """Our relation for a VG predicate ("ON" -> "on", "to left of" -> "left of"), or None."""
    from narrated.language.relations import SUPPORTED_PHRASES
    from narrated.language.tokenize import tokenize

    words = [w for w in tokenize(predicate) if w not in _FILLERS]
    phrase = " ".join(words)
    if phrase in SUPPORTED_PHRASES:
        return SUPPORTED_PHRASES[phrase]
    for variant in (phrase.replace("to left", "to the left").replace("to right", "to the right"),
                    phrase.replace("on left", "on the left").replace("on right", "on the right")):
        if variant in SUPPORTED_PHRASES:
            return SUPPORTED_PHRASES[variant]
    return None


def _name(entity: dict) -> str:
    if "name" in entity:
        return str(entity["name"])
    names = entity.get("names") or []
    return str(names[0]) if names else ""


def load_visual_genome(folder: str | Path, limit: int | None = None) -> BoxExamples:
    """Spatial relationships of a Visual Genome folder as `BoxExamples` (labels 1).

    Args:
        folder: holds ``relationships.json`` and ``image_data.json``.
        limit: stop after this many rows.

    Raises:
        FileNotFoundError: a file is missing.
        ValueError: a file is not in Visual Genome's format.
    """
    folder = Path(folder)
    for name in ("relationships.json", "image_data.json"):
        if not (folder / name).is_file():
            raise FileNotFoundError(f"{folder / name} is missing: not a Visual Genome folder")
    try:
        images = json.loads((folder / "image_data.json").read_text(encoding="utf-8"))
        relationships = json.loads((folder / "relationships.json").read_text(encoding="utf-8"))
        sizes = {int(im.get("image_id", im.get("id"))): (float(im["width"]), float(im["height"])) for im in images}
    except (json.JSONDecodeError, KeyError, TypeError) as error:
        raise ValueError(f"{folder}: not in Visual Genome's format ({error})") from error
    rows = []
    for entry in relationships:
        size = sizes.get(int(entry.get("image_id", -1)))
        if size is None:
            continue
        for rel in entry.get("relationships", []):
            relation = predicate_relation(str(rel.get("predicate", "")))
            if relation is None:
                continue
            boxes = []
            for entity in (rel["subject"], rel["object"]):
                x, y, w, h = (float(entity[k]) for k in ("x", "y", "w", "h"))
                x1, y1 = max(0.0, x), max(0.0, y)
                x2, y2 = min(size[0], x + w), min(size[1], y + h)
                boxes.append((x1 * FRAME[0] / size[0], y1 * FRAME[1] / size[1],
                              x2 * FRAME[0] / size[0], y2 * FRAME[1] / size[1]))
            if any(b[2] <= b[0] or b[3] <= b[1] for b in boxes):
                continue
            subject, obj = _name(rel["subject"]), _name(rel["object"])
            rows.append((f"{subject} {str(rel['predicate']).lower()} {obj}", *boxes, relation, 1.0, "",
                         f"{subject}/{obj}"))
            if limit is not None and len(rows) >= limit:
                break
        if limit is not None and len(rows) >= limit:
            break
    return BoxExamples.from_rows(rows, FRAME)
