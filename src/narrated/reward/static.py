"""A built-in static relation dataset that behaves like a photo collection (stands in for Visual Genome).

One image per caption, two assets, rendered in the simulator; the caption is believed true of its
image. Its biases are what the paper blames for the pretrained detector's failures; all scale with one
strength ``s`` in [0, 1] (`BiasModel.from_strength`):

* **Category <-> configuration correlation** (rate ``s``): every (subject, reference) pair of
  categories has a preferred relation -- "in" for containers, "on" for the book, otherwise a fixed
  directional relation chosen by a hash of the two names (so "duck / mug" is nearly always "behind").
  With probability ``s`` an image shows the pair in its preferred relation, else in a uniformly drawn
  one. Object words then predict the relation as well as the relation words do.
* **Inconsistent viewpoint for left/right** (rate ``0.7 s``): the caption says "left of" for an image
  showing "right of" and vice versa, as when photo captions are written from the subject's own
  viewpoint rather than the camera's.
* **Intrinsic front/back** (rate ``0.5 s``): likewise "behind" <-> "in front of", as when "behind the
  chair" refers to the chair's own back rather than the viewer's.
* **Negatives** are not annotated: training draws them at random from other images (which can show the
  same relation, as in any photo collection).

With ``s = 0`` the set is clean: every caption is true by the simulator's rule, categories carry no
information about the configuration.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass

import numpy as np

from narrated.goals import DIRECTIONAL, INVERSE_RELATION
from narrated.progressbar import bar
from narrated.reward.scenes import BoxExamples, PairRenderer, references_for, subjects_for
from narrated.sim.assets import COLORS, AssetSpec
from narrated.sim.narration import RELATION_PHRASES
from narrated.sim.placement import allowed_relations

CAPTION_TEMPLATES: tuple[str, ...] = (
    "the {subject} {relation} the {object}",
    "a {subject} {relation} a {object}",
    "{subject} {relation} {object}",
    "there is a {subject} {relation} the {object}",
    "the {subject} is {relation} the {object}",
    "a {subject} sitting {relation} a {object}",
    "photo of a {subject} {relation} a {object}",
)


@dataclass(frozen=True)
class BiasModel:
    """The photographic biases of the static set (see the module docstring).

    Attributes:
        category_bias: probability that an image shows its category pair's preferred relation.
        left_right_flip: probability that a left/right caption is written from the opposite viewpoint.
        front_back_flip: probability that a behind/in-front caption uses the reference's intrinsic front.
    """

    category_bias: float = 0.8
    left_right_flip: float = 0.56
    front_back_flip: float = 0.4

    @classmethod
    def from_strength(cls, strength: float) -> BiasModel:
        """All biases scaled by one strength in [0, 1] (rates ``s``, ``0.7 s``, ``0.5 s``)."""
        if not 0.0 <= strength <= 1.0:
            raise ValueError(f"bias strength must be in [0, 1], got {strength}")
        return cls(category_bias=strength, left_right_flip=0.7 * strength, front_back_flip=0.5 * strength)


def preferred_relation(subject: AssetSpec, reference: AssetSpec) -> str:
    """The relation a category pair is nearly always photographed in (deterministic)."""
    if reference.is_container:
        return "in"
    if reference.flat_top:
        return "on"
    digest = hashlib.sha1(f"{subject.name}/{reference.name}".encode()).digest()
    return DIRECTIONAL[digest[0] % len(DIRECTIONAL)]


def caption(subject: str, relation: str, reference: str, rng: np.random.Generator) -> str:
    """A photo-caption-style sentence, e.g. "a duck sitting in a bowl"."""
    template = CAPTION_TEMPLATES[int(rng.integers(len(CAPTION_TEMPLATES)))]
    phrases = RELATION_PHRASES[relation][0]
    return template.format(subject=subject, relation=phrases[int(rng.integers(len(phrases)))], object=reference)


def _name(spec: AssetSpec, color: str, rng: np.random.Generator) -> str:
    name = spec.names[int(rng.integers(len(spec.names)))] if rng.random() < 0.3 else spec.name
    return f"{color} {name}" if rng.random() < 0.4 else name


def build_static_set(
    size: int,
    seed: int,
    bias: BiasModel = BiasModel(),
    split: str = "seen",
    image_size: tuple[int, int] = (128, 128),
    progress: bool = False,
) -> BoxExamples:
    """Render a static captioned-image set.

    Args:
        size: number of images (one caption each).
        seed: every random choice is drawn from ``default_rng(seed)``.
        bias: the photographic biases.
        split: which assets ("seen" or "unseen").
        image_size: (width, height) of the renders.
        progress: show a progress bar.

    Returns:
        `BoxExamples` whose `labels` are 1 (captions are taken as true) and whose `true_relations`
        record what the simulator's rule says of each image.
    """
    rng = np.random.default_rng(seed)
    subjects = subjects_for(split)
    colors = list(COLORS)
    renderer = PairRenderer(image_size)
    rows: list[tuple] = []
    try:
        with bar(total=size, desc="static images", disable=not progress, leave=False) as counter:
            while len(rows) < size:
                subject = subjects[int(rng.integers(len(subjects)))]
                pool = [a for a in references_for("random", split) if a.name != subject.name]
                if rng.random() < 0.35:
                    pool = [a for a in pool if a.is_container] or pool
                reference = pool[int(rng.integers(len(pool)))]
                # no fit check: a photo may caption a subject "in" a container it overflows
                allowed = allowed_relations(reference, subject_size=None)
                if rng.random() < bias.category_bias:
                    said = preferred_relation(subject, reference)
                else:
                    said = allowed[int(rng.integers(len(allowed)))]
                shown = said
                flip = {"left of": bias.left_right_flip, "right of": bias.left_right_flip,
                        "behind": bias.front_back_flip, "in front of": bias.front_back_flip}.get(said, 0.0)
                if rng.random() < flip:
                    shown = INVERSE_RELATION[said]
                pair_colors = (colors[int(rng.integers(len(colors)))], colors[int(rng.integers(len(colors)))])
                rendered = renderer.render_pair(subject, reference, shown, rng, pair_colors)
                if rendered is None:
                    continue
                subject_box, object_box, truth = rendered
                text = caption(_name(subject, pair_colors[0], rng), said, _name(reference, pair_colors[1], rng), rng)
                rows.append((text, subject_box, object_box, said, 1.0, "|".join(sorted(truth)),
                             f"{subject.name}/{reference.name}"))
                counter.update(1)
    finally:
        renderer.close()
    return BoxExamples.from_rows(rows, image_size)
