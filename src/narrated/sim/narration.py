"""How the scripted teacher narrates a demonstration: present-tense templates with varied wording.

Variation comes from the template (progressive, declarative, "now ... goes", "let me ..."), fillers
("okay, now", "um"), synonyms of objects and relations, and whether the colour is said.
"""

from __future__ import annotations

import numpy as np

from narrated.sim.assets import AssetSpec

#: Phrases for each relation; the second list holds motion-only phrases ("into", "onto").
RELATION_PHRASES: dict[str, tuple[tuple[str, ...], tuple[str, ...]]] = {
    "in": (("in", "inside", "inside of"), ("into",)),
    "on": (("on", "on top of"), ("onto",)),
    "behind": (("behind", "in back of"), ()),
    "in front of": (("in front of",), ()),
    "left of": (("to the left of", "left of", "on the left side of"), ()),
    "right of": (("to the right of", "right of", "on the right side of"), ()),
}

#: (template, is_motion): motion templates describe the act ("I am putting X into Y").
TEMPLATES: tuple[tuple[str, bool], ...] = (
    ("I am placing the {subject} {relation} the {object}", True),
    ("I am putting the {subject} {relation} the {object}", True),
    ("now the {subject} goes {relation} the {object}", True),
    ("I'm moving the {subject} {relation} the {object}", True),
    ("let me place the {subject} {relation} the {object}", True),
    ("I am setting the {subject} down {relation} the {object}", True),
    ("the {subject} is now {relation} the {object}", False),
    ("now I put the {subject} {relation} the {object}", True),
    ("I am dropping the {subject} {relation} the {object}", True),
    ("here the {subject} ends up {relation} the {object}", False),
)

FILLERS: tuple[str, ...] = ("", "", "", "okay, ", "okay, now ", "um, ", "and ", "alright, ", "so ")


def noun_phrase(spec: AssetSpec, color: str, rng: np.random.Generator, say_color: float = 0.6) -> str:
    """A way to name an object: a name or synonym, with its colour at probability `say_color`."""
    names = spec.names
    name = names[0] if rng.random() < 0.5 else names[int(rng.integers(len(names)))]
    return f"{color} {name}" if rng.random() < say_color else name


def narrate(
    relation: str,
    subject: tuple[AssetSpec, str],
    reference: tuple[AssetSpec, str],
    rng: np.random.Generator,
    say_color: float = 0.6,
) -> str:
    """One utterance for a demonstration that brings `subject` into `relation` with `reference`.

    Args:
        relation: the target relation.
        subject: (spec, colour) of the moved object.
        reference: (spec, colour) of the reference object.
        rng: the random generator every choice is drawn from.
        say_color: probability of naming an object with its colour.
    """
    template, is_motion = TEMPLATES[int(rng.integers(len(TEMPLATES)))]
    static, motion = RELATION_PHRASES[relation]
    phrases = static + (motion if is_motion and template.count("{relation}") else ())
    phrase = phrases[int(rng.integers(len(phrases)))]
    filler = FILLERS[int(rng.integers(len(FILLERS)))]
    text = template.format(
        subject=noun_phrase(*subject, rng, say_color),
        relation=phrase,
        object=noun_phrase(*reference, rng, say_color),
    )
    if filler and text.split()[0] in ("I", "I'm"):
        return filler + text
    if filler:
        return filler + text[0].lower() + text[1:]
    return text
